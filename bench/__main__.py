import sys

from .benchmark import bench

bench(quick="--quick" in sys.argv)
