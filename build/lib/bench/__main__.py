import sys

from .benchmark import bench

if __name__ == "__main__":          # Dask's worker processes import this module again
    bench(quick="--quick" in sys.argv)
