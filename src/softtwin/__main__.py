"""``python -m softtwin``: the ``softtwin`` command line (see :mod:`softtwin.cli`)."""

from softtwin.cli import run

__all__: list[str] = []

if __name__ == "__main__":
    run()
