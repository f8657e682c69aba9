"""Message types of a bag: full definitions and type hashes (rosbags), and the message classes.

- `TypeCatalog`: the `ros2msg` text of a type as rosbag2 stores it in a schema (the type's own
  `.msg` text, then every type it uses after a line of 80 `=` and `MSG: pkg/Type`) and its RIHS01
  type hash, from rosbags' typestore `Stores.ROS2_JAZZY`; a type it does not know (the project's
  `ftc_interfaces`) is registered from the installed `.msg` files under
  `<prefix>/share/<package>/msg/`, searched in `AMENT_PREFIX_PATH` and `sys.prefix`. The
  recorder's schemas, the Foxglove bridge's and the readers' typestore all come from it.
- `typestore()`: that store with `ftc_interfaces` registered, for deserialising (the readers).
- `message_class('pkg/msg/Type')`: the generated Python class (rosidl), which the nodes need to
  create publishers and subscriptions of a recorded type; importing it needs no rclpy.
"""
import importlib
import os
import re
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Any


class TypeCatalog:
    """Full message definitions (rosbag2's concatenated `.msg` text) and RIHS01 hashes by type.

    `definition('pkg/msg/Type') -> (text, 'RIHS01_...')`; raises KeyError naming the type when
    neither the Jazzy store nor an installed `.msg` file defines it (or one of its fields' types).
    `service_definitions('pkg/srv/Name') -> (request text, response text)`: the same full
    definitions of a service's two messages, from the installed `.srv` file (the `ros2msg`
    schemas of a service, as foxglove_bridge advertises them).
    """

    def __init__(self, prefixes: Iterable[str | os.PathLike[str]] | None = None) -> None:
        from rosbags.typesys import Stores, get_typestore
        self._store = get_typestore(Stores.ROS2_JAZZY)
        if prefixes is None:
            prefixes = [p for p in os.environ.get('AMENT_PREFIX_PATH', '').split(os.pathsep) if p]
            prefixes.append(sys.prefix)
        self._prefixes = [Path(p) for p in prefixes]
        self._loaded_packages: set[str] = set()
        self._cache: dict[str, tuple[str, str]] = {}

    def _share_dir(self, package: str, kind: str = 'msg') -> Path | None:
        for prefix in self._prefixes:
            folder = prefix / 'share' / package / kind
            if folder.is_dir():
                return folder
        return None

    @property
    def store(self) -> Any:
        """The rosbags typestore with every package registered so far."""
        return self._store

    def load_package(self, package: str) -> bool:
        """Register every .msg of `package` found in a prefix; False if none was found."""
        from rosbags.typesys import get_types_from_msg
        if package in self._loaded_packages:
            return False
        self._loaded_packages.add(package)
        folder = self._share_dir(package)
        if folder is None:
            return False
        types: dict[str, Any] = {}
        for path in sorted(folder.glob('*.msg')):
            types.update(get_types_from_msg(path.read_text(), f'{package}/msg/{path.stem}'))
        known = set(self._store.fielddefs)
        self._store.register({k: v for k, v in types.items() if k not in known})
        return True

    def definition(self, type_name: str) -> tuple[str, str]:
        """(ros2msg text, RIHS01 hash) of `type_name`, loading the packages it needs from the
        prefixes; KeyError naming what is missing."""
        from rosbags.typesys.base import TypesysError
        if type_name in self._cache:
            return self._cache[type_name]
        for _ in range(32):  # each missing package is loaded once, then retried
            try:
                text, _md5 = self._store.generate_msgdef(type_name, ros_version=2)
                digest = self._store.hash_rihs01(type_name)
                break
            except (KeyError, TypesysError) as err:
                found = re.search(r"([A-Za-z0-9_]+)/(?:msg/)?[A-Za-z0-9_]+", str(err))
                missing = found.group(0) if found else type_name
                package = missing.split('/')[0]
                if not self.load_package(package):
                    raise KeyError(f'no message definition for {type_name} '
                                   f'(missing {missing})') from None
        else:
            raise KeyError(f'no message definition for {type_name}')
        self._cache[type_name] = (text, digest)
        return text, digest

    def service_definitions(self, service_type: str) -> tuple[str, ...]:
        """(request, response) definitions of `service_type` (pkg/srv/Name) from its .srv file."""
        from rosbags.typesys import get_types_from_msg
        package, _kind, name = service_type.split('/')
        folder = self._share_dir(package, 'srv')
        path = None if folder is None else folder / f'{name}.srv'
        if path is None or not path.is_file():
            raise KeyError(f'no service definition for {service_type} (no {name}.srv installed '
                           f'in share/{package}/srv of {", ".join(map(str, self._prefixes))})')
        parts = re.split(r'^---[ \t]*$', path.read_text(), maxsplit=1, flags=re.MULTILINE)
        if len(parts) != 2:
            raise KeyError(f'no service definition for {service_type}: {path} has no --- line')
        texts: list[str] = []
        for part, text in zip(('Request', 'Response'), parts):
            # Registered as a message of the package: rosbags resolves the field types of a
            # definition relative to its name's namespace (pkg/msg/).
            alias = f'{package}/msg/{name}_{part}'
            if alias not in self._store.fielddefs:
                self._store.register(get_types_from_msg(text, alias))
            texts.append(self.definition(alias)[0])
        return tuple(texts)


def typestore() -> Any:
    """rosbags typestore: ROS 2 Jazzy plus every installed ftc_interfaces message."""
    catalog = TypeCatalog()
    catalog.load_package('ftc_interfaces')
    return catalog.store


def message_class(type_name: str) -> Any:
    """`pkg/msg/Type` (or `pkg/srv/Type`) -> the Python class pkg.msg.Type
    (ImportError/AttributeError if absent, ValueError if the name has not three parts)."""
    package, kind, name = type_name.split('/')
    return getattr(importlib.import_module(f'{package}.{kind}'), name)
