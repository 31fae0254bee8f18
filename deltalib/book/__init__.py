"""What serves only the book: figures, explorers, the thesis as printed, tables and glue.

The core package (``deltalib`` without this sub-package) never imports from here; the
chapter notebooks do.
"""
