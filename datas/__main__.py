import sys

from datas.cli import main

sys.exit(main())
