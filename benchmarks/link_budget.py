"""Airtime of one ranging exchange per modem bit rate, from the real MAVLink frame lengths.

    python benchmarks/link_budget.py [--slot 2.0] [--latency 0.05] [--period 0.1] [--range 50]

For each bit rate: ping and reply frame lengths (MAVLink 2, unsigned, trailing zeros
truncated), their airtimes, the shortest turnaround a leader can honour (ping airtime +
processing latency + one control period), the whole exchange (ping start to reply
delivered) at the given range, and whether it fits the TDMA slot.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

from medusa_onboard.acoustics.messages import AcousticCodec, RangePing, RangeReply  # noqa: E402

RATES = (40.0, 100.0, 300.0, 500.0, 1000.0)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--slot", type=float, default=2.0, help="TDMA slot [s]")
    p.add_argument("--latency", type=float, default=0.05, help="modem processing latency [s]")
    p.add_argument("--period", type=float, default=0.1, help="control/lockstep period [s]")
    p.add_argument("--range", type=float, default=50.0, help="follower-leader range [m]")
    p.add_argument("--sound-speed", type=float, default=1500.0)
    a = p.parse_args()
    f, l2 = AcousticCodec(1, (2,)), AcousticCodec(2, (1,))
    # the longest frames: every extension field sent (the ping's mode and depth, the
    # reply's crab); a surface mission's ping has no depth byte (one byte shorter)
    ping = max(len(f.encode(RangePing(1, 2, s, status=15, depth=63.5))) for s in range(256))
    reply = max(len(l2.encode(RangeReply(2, 1, s, 3.0, crab=0.1))) for s in range(256))
    prop = a.range / a.sound_speed
    print(f"# ping {ping} bytes, reply {reply} bytes (longest), range {a.range:.0f} m "
          f"({prop * 1e3:.0f} ms one way), processing latency {a.latency} s, "
          f"control period {a.period} s, slot {a.slot} s")
    print("| bit rate [bit/s] | ping airtime [s] | reply airtime [s] | min turnaround [s] |"
          " exchange [s] | range latency [s] | fits the slot |")
    print("|---|---|---|---|---|---|---|")
    for br in RATES:
        t_ping, t_reply = 8 * ping / br, 8 * reply / br
        turnaround = t_ping + a.latency + a.period
        exchange = prop + turnaround + prop + t_reply + a.latency
        latency = turnaround / 2 + t_reply + a.latency + a.period / 2
        print(f"| {br:.0f} | {t_ping:.3f} | {t_reply:.3f} | {turnaround:.3f} | {exchange:.3f} | "
              f"{latency:.3f} | {'yes' if exchange <= a.slot else 'NO'} |")


if __name__ == "__main__":
    main()
