"""``python -m dgenv ...``: the same command line as the ``dgenv`` script (``dgenv.cli``)."""

from .cli import main

if __name__ == "__main__":
    raise SystemExit(main())
