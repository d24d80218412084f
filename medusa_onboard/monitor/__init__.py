"""The ground station, ``medusa-monitor`` (beside the daemon on the top floor; the two never
import each other).

- ``fleet``: the pure fleet model (vehicles, formation, alerts, log) from MAVLink messages;
- ``commands``: Contract 2's commands, signed with each vehicle's key;
- ``sources``: a live pymavlink connection (recorded to a ``.tlog``) or a ``.tlog`` replay;
- ``app``: the textual dashboard; ``plot``: the paper's figures from a ``.tlog``;
- ``cli``: ``medusa-monitor`` and its subcommands.
"""
