"""curlnav: map-free curl-field navigation for small differential-drive robots."""

from importlib.metadata import PackageNotFoundError, version

try:  # the one version number is pyproject.toml's, as installed
    __version__ = version("curlnav")
except PackageNotFoundError:  # run from a source tree that was never installed
    __version__ = "0+unknown"
