"""FARA-AT2 description: the URDF (single source of the robot model) and drive-train data.

Both files are package data, found with importlib.resources so that the core locates them in a
source checkout, an editable install and a colcon install alike.
"""
from importlib.resources import files
import pathlib

__all__ = ['urdf_path', 'drive_train_path']


def _resource(*parts: str) -> pathlib.Path:
    # files() gives a real directory for every non-zipped install (the only kind used here);
    # pathlib.Path makes the result usable by C++ parsers such as Pinocchio's.
    return pathlib.Path(str(files(__name__).joinpath(*parts)))


def urdf_path() -> pathlib.Path:
    """Path of ``urdf/fara_at2.urdf``."""
    return _resource('urdf', 'fara_at2.urdf')


def drive_train_path() -> pathlib.Path:
    """Path of ``config/drive_train.yaml`` (motor and encoder data URDF has no tag for)."""
    return _resource('config', 'drive_train.yaml')
