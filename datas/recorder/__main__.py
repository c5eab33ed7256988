"""``python -m datas.recorder acquire|replay|event ...`` (the same handlers as ``datas``)."""

import sys

from datas.recorder.cli import main

sys.exit(main())
