"""``python -m dgenv.scenario_sets``: regenerate the frozen scenario sets (see ``build.py``)."""

import sys

from .build import main

sys.exit(main())
