import sys

from detta_studio.cli import main

sys.exit(main())
