"""``python -m fitmatch``: the ``fitmatch`` command."""

from fitmatch.cli import main

if __name__ == "__main__":
    main()
