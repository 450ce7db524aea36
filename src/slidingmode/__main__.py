"""``python -m slidingmode``: the ``slidingmode`` command (the console script's entry)."""

from _slidingmode import entry

if __name__ == "__main__":
    entry()
