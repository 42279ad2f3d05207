"""ta40_task: offline-programmed, vision-localised task execution for a TA-40 subsea manipulator."""

from importlib.metadata import PackageNotFoundError, version

try:
    __version__ = version("ta40_task")
except PackageNotFoundError:  # running from a source tree that was never installed
    __version__ = "0.0.0+unknown"
