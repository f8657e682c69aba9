"""The composed graph: several nodes in one process under one executor, as a ROS 2 component
container (rclcpp_components' component_container) runs them.

    python -m fara_bringup.container --node MODULE:CLASS [--ros-args ...] --node MODULE:CLASS ...

Each `--node` names a node class (as a component's plugin name does) and is followed by that
node's own ROS arguments (parameter files, -p overrides), given to the node as `cli_args`, so
each node reads exactly the parameters it would read in a process of its own. The nodes are
created in the order given and spin on one EventsExecutor (ftc_ros_common.node_main.run_nodes):
messages between them still go through the middleware (rclpy has no intra-process transport),
but no process switch and no cold cache sits between two callbacks (docs/performance.md).
A configuration error of any node ends the container with exit code 2, naming the node.
"""
import importlib
import sys

from ftc_ros_common.node_main import EXIT_CONFIGURATION, run_nodes

USAGE = 'usage: python -m fara_bringup.container --node MODULE:CLASS [--ros-args ...] ...'


def parse(argv):
    """[(plugin, cli_args)] from the argument list (without the program name)."""
    nodes = []
    for arg in argv:
        if arg == '--node':
            nodes.append([None, []])
        elif not nodes:
            raise ValueError(f'{arg!r} before the first --node')
        elif nodes[-1][0] is None:
            nodes[-1][0] = arg
        else:
            nodes[-1][1].append(arg)
    if not nodes or any(plugin is None for plugin, _ in nodes):
        raise ValueError('every --node needs a MODULE:CLASS')
    return [(plugin, args) for plugin, args in nodes]


def load(plugin):
    """The node class named 'module:Class'."""
    module_name, _, class_name = plugin.partition(':')
    if not class_name:
        raise ValueError(f'{plugin!r} is not MODULE:CLASS')
    try:
        return getattr(importlib.import_module(module_name), class_name)
    except (ImportError, AttributeError) as err:
        raise ValueError(f'cannot load node class {plugin!r}: {err}') from None


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    try:
        nodes = [(plugin, load(plugin), {'cli_args': args}) for plugin, args in parse(argv)]
    except ValueError as err:
        print(f'container: {err}\n{USAGE}', file=sys.stderr)
        sys.exit(EXIT_CONFIGURATION)
    run_nodes(nodes, args=[sys.argv[0]], prog='container')


if __name__ == '__main__':
    main()
