"""``python -m upp.gui [overrides]``: the same as ``upp-gui``."""

from upp.cli import gui_main

if __name__ == "__main__":
    gui_main()
