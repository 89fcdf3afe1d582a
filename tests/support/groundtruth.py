"""Ground truth for topic-level tests: where the target really is in each rendered image.

The maths lives in ``ros_ws/tools/groundtruth.py`` so the demo measures the same way; this module
re-exports it for the tests (``from groundtruth import true_pixels``).
"""

from pathlib import Path
import sys

_WS = str(Path(__file__).resolve().parents[2] / 'ros_ws')
if _WS not in sys.path:
    sys.path.insert(0, _WS)

from tools.groundtruth import *  # noqa: E402,F401,F403
from tools.groundtruth import __all__  # noqa: E402,F401
