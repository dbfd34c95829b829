"""`python -m wavepeer ...` runs the command line, like the `wavepeer` script."""

from __future__ import annotations

from wavepeer.cli import main

if __name__ == "__main__":
    main(prog_name="wavepeer")
