"""Test set-up: unit tests import the packages from src/ (so they test the working tree);
integration tests start the installed executables through the ament index."""

from pathlib import Path
import sys

REPO = Path(__file__).resolve().parents[1]
for package in sorted((REPO / 'src').iterdir()):
    if (package / 'package.xml').is_file():
        sys.path.insert(0, str(package))
sys.path.insert(0, str(Path(__file__).resolve().parent))
