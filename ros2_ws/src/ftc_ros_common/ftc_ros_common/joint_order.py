"""Per-joint fields of an incoming message in the node's own joint order (URDF order).

A message names its joints (`JointState.name`, `FaultEstimate.joint_names`); a publisher may
list them in another order or add joints of its own (a gripper, another arm), and a message with
no names is taken to be in URDF order. `JointOrder.pick` returns the wanted fields as float arrays
in URDF order, or the reason the message cannot be used (a joint missing, a field of the wrong
length, a value not finite); the index of each distinct name list is computed once.
"""
import numpy as np


class JointOrder:
    """Maps the joint names of messages onto `joint_names`."""

    def __init__(self, joint_names):
        self.joint_names = tuple(joint_names)
        self._index = {}          # names tuple -> index list, None (already in order) or a reason

    def index(self, names):
        """None if `names` is empty or already in order, else the index list that orders a field
        given in `names` order; a str (the reason) if a joint is missing."""
        names = tuple(names)
        if names not in self._index:
            if not names or names == self.joint_names:
                self._index[names] = None
            elif set(self.joint_names) <= set(names):
                self._index[names] = [names.index(j) for j in self.joint_names]
            else:
                missing = [j for j in self.joint_names if j not in names]
                self._index[names] = f'joint names {list(names)} lack {missing}'
        return self._index[names]

    def pick(self, names, nan_ok=(), **fields):
        """(arrays, None) with one float array per field (in keyword order) in URDF order, or
        (None, reason). Non-finite values are refused, except NaN in the fields named in
        `nan_ok` (a NaN effort: a period the drive's brakes held the joints)."""
        index = self.index(names)
        if isinstance(index, str):
            return None, index
        size = len(self.joint_names) if index is None else len(names)
        wrong = [f'{len(v)} {key}' for key, v in fields.items() if len(v) != size]
        if wrong:
            return None, f'{", ".join(wrong)} for {size} joints'
        # one array of every field (a row each) and one finiteness check: a few us per message
        table = np.array(list(fields.values()), dtype=float).reshape(len(fields), size)
        if index is not None:
            table = table[:, index]
        finite = np.isfinite(table)
        if not finite.all():
            for row, key in enumerate(fields):
                if key in nan_ok:
                    finite[row] |= np.isnan(table[row])
            if not finite.all():
                bad = [f'{key} {table[row].tolist()}' for row, key in enumerate(fields)
                       if not finite[row].all()]
                return None, f'non-finite {", ".join(bad)}'
        return list(table), None
