"""What serves only the book: figures, explorers, the thesis as printed, tables, glue and
the chapters' studies.

* :mod:`deltalib.book.figures`: plotly figures of the chapters and ``show``, which draws
  them in JupyterLab and, offline, in the static book.
* :mod:`deltalib.book.widgets`: live ipywidgets explorers for JupyterLab.
* :mod:`deltalib.book.thesis`: the thesis's chapter 2 formulas and Appendix GA fitness as
  printed, to compare with the library's models.
* :mod:`deltalib.book.tables`: Markdown tables of computed values.
* :mod:`deltalib.book.glue`: glue of computed values into the text, as plain Python values.
* :mod:`deltalib.book.studies`: studies the chapters show (grid convergence, containment
  and cost comparisons).

The core package (``deltalib`` without this sub-package) never imports from here
(``tests/test_book_separation.py`` checks it); the chapter notebooks do.  The thesis's
numbers live in :mod:`deltalib.casestudy`, in the core.
"""
