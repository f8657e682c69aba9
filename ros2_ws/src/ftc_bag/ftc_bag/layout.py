"""What a bag of this project is on disk, and the one error of the bag package.

A bag is a rosbag2 directory `<name>/` holding `metadata.yaml` and `<name>_0.mcap`, as
`ros2 bag record -s mcap` writes it (ftc_bag.writing says record by record). The names here are
shared by the writer, the readers, the recovery and the replay.
"""
from importlib.metadata import PackageNotFoundError, version

METADATA_VERSION = 9          # rosbag2 Jazzy
ROS_DISTRO = 'jazzy'
STORAGE_IDENTIFIER = 'mcap'
MCAP_MAGIC = b'\x89MCAP0\r\n'
ROSBAG2_RECORD = 'rosbag2'    # MCAP metadata record of rosbag2's MCAP plugin
RUN_RECORD = 'ftc_run'        # MCAP metadata record: the launcher's and the recorder's facts
RECORDING_RECORD = 'ftc_recording'   # MCAP metadata record written when the recorder stops
NS_PER_S = 1_000_000_000

# storage_preset -> (compression, chunk size in bytes); names as rosbag2's MCAP plugin.
# rosbag2's default chunk size is the C++ writer's 768 KiB. 'fastwrite' (no chunks) is not
# offered: without chunks there is nothing to close in time (ftc_bag.writing).
PRESETS = {
    'none': ('', 768 * 1024),
    'zstd_fast': ('zstd', 768 * 1024),
    'zstd_small': ('zstd', 4 * 1024 * 1024),
}

RECOVER_HINT = 'if the recorder was killed, ftc_bag_recover <bag> rebuilds it'


class BagError(Exception):
    """A bag that cannot be read, written, recovered or replayed; the message (one line) says
    which path and why."""


def first_line(err: BaseException) -> str:
    """The first line of an exception's message, else its class name."""
    text = str(err).strip()
    return text.splitlines()[0] if text else type(err).__name__


def package_version(name: str) -> str:
    """The installed version of the distribution `name`, 'unknown' when it is not installed."""
    try:
        return version(name)
    except PackageNotFoundError:
        return 'unknown'
