"""Imported by the runner's fork server when it starts (the runner's preload list): the fork
server ends with the runner (:func:`imuflow.runtime.lifeline.end_with_parent`), and with it,
by the same signal, every node it forked."""

from imuflow.runtime.lifeline import end_with_parent, name_process

end_with_parent()
name_process("imuflow-fork")   # in `top`: the fork server; each node renames itself
