"""The names of the graph's interfaces, in one place (rclpy-free; docs/interfaces.md).

ROS naming (design article "Topic and Service name mapping to DDS", REP 135): the graph's own
topics are relative, so that each node resolves them in its namespace and a whole graph runs
under one (`launch_graph.py --namespace /arm1`: /arm1/joint_states, /arm1/sim/driver_status,
...); /clock and /diagnostics are global by ROS convention (rclpy's time source subscribes to
/clock, the diagnostics tools read /diagnostics), and so is /rosout; the services are private
to the node that offers them (`~/start` of fara_sim_driver is /<ns>/fara_sim_driver/start).

A graph is one simulated arm with its own simulated time, so under a namespace the launcher
remaps the two globals into it (`remap_rules`: /arm1/clock, /arm1/diagnostics), as a launch file
does for one simulator per robot: two graphs in one ROS domain then share no topic. `resolve`
gives the name an interface has under a namespace, `at_root` the name it would have at the root
(what the analysis reads, so that a bag recorded under /arm1 reads as one recorded at the root),
`in_namespace` whether a topic is one of the namespace's (what the recorder records and the
Foxglove bridge advertises).
"""
import re

# Topics, relative to the graph's namespace.
JOINT_STATES = 'joint_states'
TRUE_JOINT_STATES = 'sim/true_joint_states'
DRIVER_STATUS = 'sim/driver_status'
JOINT_TORQUE_COMMAND = 'joint_torque_command'
FAULT_ESTIMATE = 'ftc/fault_estimate'
CONTROLLER_STATE = 'ftc/controller_state'
ACTIVE_FAULTS = 'ftc/active_faults'
DESIRED_JOINT_STATES = 'desired_joint_states'   # bags of an older graph only (bag_reader)
# Global by ROS convention; remapped into a namespace by the launcher (remap_rules).
CLOCK = '/clock'
DIAGNOSTICS = '/diagnostics'
REMAPPED_GLOBALS = (CLOCK, DIAGNOSTICS)

# The nodes and their private services (`~/<name>` of the node).
DRIVER = 'fara_sim_driver'
OBSERVER = 'ftc_observer'
CONTROLLER = 'ftc_controller'
INJECTOR = 'ftc_fault_injector'
RECORDER = 'ftc_recorder'
START = '~/start'                     # ftc_interfaces/StartRun of the driver
INJECT_FAULT = '~/inject_fault'       # ftc_interfaces/InjectFault of the injector
CLEAR_FAULTS = '~/clear_faults'       # ftc_interfaces/ClearFaults of the injector
LIST_FAULTS = '~/list_faults'         # ftc_interfaces/ListFaults of the injector
SET_CONTROLLER = '~/set_controller'   # ftc_interfaces/SetController of the controller
FLUSH = '~/flush'                     # ftc_interfaces/FlushRecording of the recorder

# Every topic the graph's nodes publish, what a recording must hold.
GRAPH_TOPICS = (CLOCK, JOINT_STATES, TRUE_JOINT_STATES, DRIVER_STATUS, JOINT_TORQUE_COMMAND,
                FAULT_ESTIMATE, CONTROLLER_STATE, ACTIVE_FAULTS, DIAGNOSTICS)
# The topics on which the final step of a run appears once the nodes have answered the final
# state (the driver's state, truth, clock and status, the observer's estimate, the controller's
# command and controller state): nothing of the run is published after these.
FINAL_STEP_TOPICS = (CLOCK, JOINT_STATES, TRUE_JOINT_STATES, DRIVER_STATUS, FAULT_ESTIMATE,
                     JOINT_TORQUE_COMMAND, CONTROLLER_STATE)
DRIVER_OUTPUTS = (CLOCK, JOINT_STATES, TRUE_JOINT_STATES, DRIVER_STATUS)

_TOKEN = re.compile(r'[A-Za-z_][A-Za-z0-9_]*')


def namespace(text):
    """`text` as a fully qualified namespace: '' or '/' -> '/', 'arm1' or '/arm1/' -> '/arm1'.
    Raises ValueError naming the rule a name breaks (ROS names: tokens of letters, digits and
    underscores, not starting with a digit, separated by single slashes)."""
    if not isinstance(text, str):
        raise ValueError(f'namespace must be a string, got {text!r}')
    tokens = text.strip('/').split('/') if text.strip('/') else []
    bad = [t for t in tokens if not _TOKEN.fullmatch(t)]
    if bad:
        raise ValueError(f'namespace {text!r}: {bad[0]!r} is not a ROS name token (letters, '
                         'digits and underscores, not starting with a digit, no empty part)')
    return '/' + '/'.join(tokens)


def resolve(name, ns='/'):
    """The fully qualified name of the graph interface `name` in namespace `ns`: a relative
    name is put under `ns`, a remapped global (/clock, /diagnostics) too (remap_rules), any
    other global name stays. `~/x` names need their node: use `service`."""
    ns = namespace(ns)
    if name.startswith('~'):
        raise ValueError(f'{name!r} is private to a node: resolve it with service(node, name)')
    if name.startswith('/'):
        if ns == '/' or name not in REMAPPED_GLOBALS:
            return name
        name = name[1:]
    return f'{ns.rstrip("/")}/{name}'


def service(node, name, ns='/'):
    """The fully qualified name of the private service `name` (`~/start`) of `node` in `ns`."""
    if not name.startswith('~/'):
        raise ValueError(f'service {name!r} of {node}: expected a private name (~/...)')
    return resolve(f'{node}/{name[2:]}', ns)


def remap_rules(ns):
    """The remapping rules (for `--ros-args -r RULE`) that run a node in `ns`: its namespace,
    and /clock and /diagnostics into it; none at the root."""
    ns = namespace(ns)
    if ns == '/':
        return []
    return [f'__ns:={ns}'] + [f'{name}:={name[1:]}' for name in REMAPPED_GLOBALS]


def at_root(topic, ns):
    """The name `topic` (fully qualified, recorded in `ns`) has when its graph runs at the
    root: /arm1/joint_states -> /joint_states, /arm1/clock -> /clock; None for a topic outside
    `ns` (the global ones, e.g. /rosout, or another graph's)."""
    ns = namespace(ns)
    if ns == '/':
        return topic
    prefix = ns + '/'
    return '/' + topic[len(prefix):] if topic.startswith(prefix) else None


def in_namespace(topic, ns):
    """Whether `topic` (fully qualified) is one of the graph's in `ns`: any topic at the root;
    under a namespace, those under it (not the global ones, e.g. /rosout, nor another graph's).
    What the recorder records and the Foxglove bridge advertises unless told otherwise."""
    return at_root(topic, ns) is not None


def from_root(name, ns):
    """The name the graph's interface named `name` at the root has in `ns` (at_root's
    inverse): /ftc_fault_injector/inject_fault -> /arm1/ftc_fault_injector/inject_fault."""
    ns = namespace(ns)
    if not name.startswith('/'):
        raise ValueError(f'{name!r}: expected a name at the root (/...)')
    return name if ns == '/' else ns + name


def graph_namespace(topics):
    """The namespace the graph ran in, from the fully qualified topic names of a recording:
    '/' when none of the graph's topics is found. Each topic is matched by the longest name of
    the graph's it ends with (/sim/true_joint_states is the root's, not /sim's joint_states).
    Raises ValueError when the topics are those of graphs in several namespaces."""
    relative = sorted({name.lstrip('/') for name in GRAPH_TOPICS}, key=len, reverse=True)
    found = set()
    for topic in topics:
        for name in relative:
            if topic == '/' + name or topic.endswith('/' + name):
                found.add(topic[:-len(name) - 1] or '/')
                break
    if len(found) > 1:
        raise ValueError(f'topics of graphs in several namespaces ({", ".join(sorted(found))})')
    return found.pop() if found else '/'
