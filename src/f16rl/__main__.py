import sys

from f16rl.cli import main

sys.exit(main())
