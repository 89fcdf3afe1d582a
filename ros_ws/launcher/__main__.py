"""``python ros_ws/launcher ...`` (or ``python -m launcher`` with ros_ws on the path)."""

from pathlib import Path
import sys

if __package__ in (None, ''):
    # Run as a directory: make the package importable by its name.
    sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from launcher.cli import main  # noqa: E402

if __name__ == '__main__':
    sys.exit(main())
