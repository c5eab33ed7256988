from datas.cli import main
import sys

sys.exit(main())
