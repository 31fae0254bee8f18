"""``jupyter-book build`` with Sphinx reading the pages in several processes.

Usage: ``python book/_ext/build_parallel.py JOBS ARGS...``, where ARGS are those of
``jupyter-book build``; ``make book-ci`` (and so ``make test``) calls it.

Jupyter Book 1's command line always builds with one Sphinx process, although its
``jupyter_book.sphinx.build_sphinx`` takes a ``jobs`` argument (Sphinx's ``-j``).  The
notebooks execute while their pages are read (inline, so that their ``{eval}`` roles are
evaluated in the same kernel), so one process executes the twelve chapters one after the
other while the other cores stay idle.  With JOBS processes Sphinx forks readers that
each read (and so execute) pages, then merges what they read in the main process; every
extension the book uses is safe for it (``deltalib_book._PARALLEL_READ_SAFE`` declares the
two that do not say so; without them Sphinx reads in one process).  JOBS 1 is the usual
build.

Sphinx gives each reader a fixed share of the pages in their order (8 of the 17 here,
with two processes), and the chapters' execution times differ by a factor of ten: one
reader would get chapters 4-11 and the other little.  So each reader here reads one page
and the next page goes to the first reader free, which keeps the processes busy until
the last chapters.
"""

from __future__ import annotations

import functools
import sys


def main(argv: list[str]) -> int:
    if not argv or not argv[0].isdigit() or int(argv[0]) < 1:
        print(f"usage: build_parallel.py JOBS ARGS... (JOBS a whole number >= 1, got "
              f"{argv[0] if argv else 'nothing'!r})", file=sys.stderr)
        return 2
    jobs = int(argv[0])
    import jupyter_book.cli.main as cli
    import jupyter_book.sphinx
    import sphinx.builders

    # Sphinx 7.4's Builder._read_parallel splits the pages with this name of its module
    sphinx.builders.make_chunks = lambda docnames, nproc, maxbatch=None: [[d] for d in docnames]

    # the command imports build_sphinx from its module when it runs
    jupyter_book.sphinx.build_sphinx = functools.partial(jupyter_book.sphinx.build_sphinx, jobs=jobs)
    try:
        cli.main.main(args=["build", *argv[1:]], prog_name="jupyter-book")
    except SystemExit as stop:
        return stop.code if isinstance(stop.code, int) else 1
    except RuntimeError as failed:  # jupyter-book's "error in building your book" box
        print(failed, file=sys.stderr)  # the cause is above it, in Sphinx's own words
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
