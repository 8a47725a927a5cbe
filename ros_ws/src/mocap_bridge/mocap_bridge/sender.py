"""dtrack_sender: sends DTrack2 datagrams over UDP (synthetic motion, a recording, or a .dtrack log).

For tests, benchmarks and trying the node without a tracking system:

    dtrack_sender --rate 60 --frames 600 --bodies 20 --markers 50 [--skip-every 100] [--port 5000]
    dtrack_sender --input run.dtrack          # replays a recorded stream with its timing
    dtrack_sender --input walk.c3d --rate 60  # any file a Recording can be read from
"""

from __future__ import annotations

import argparse
import math
import sys
import time

import numpy as np

from mocap_bridge.dtrack import format_frame
from mocap_bridge.sources import (
    MocapFileError,
    UdpSender,
    check_input_file,
    read_dtrack_log,
    read_recording,
    recording_to_datagrams,
)


def synthetic_frame(k: int, rate: float, bodies: int, markers: int, frame_number: int,
                    untracked: bool = False) -> str:
    """Bodies on circles (radius 1 m, id-dependent phase) turning about z; markers on a helix."""
    t = k / rate
    out_bodies = []
    for i in range(bodies):
        a = 0.5 * t + 2 * math.pi * i / max(bodies, 1)
        c, s = math.cos(a), math.sin(a)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        quality = -1.0 if untracked and i == 0 else 1.0
        out_bodies.append((i, quality, np.array([c, s, 0.5 + 0.01 * i]), rot))
    out_markers = [(j + 1, 1.0, np.array([math.cos(t + j), math.sin(t + j), 0.02 * j]))
                   for j in range(markers)]
    return format_frame(frame_number, t, bodies=out_bodies, markers=out_markers,
                        calibrated_bodies=bodies if bodies else None)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog='dtrack_sender', description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument('--host', default='127.0.0.1')
    ap.add_argument('--port', type=int, default=5000)
    ap.add_argument('--interface', default='', help='outgoing interface address for a multicast --host')
    ap.add_argument('--rate', type=float, default=60.0, help='frames per second (0: as fast as possible)')
    ap.add_argument('--frames', type=int, default=600, help='frames to send (synthetic motion)')
    ap.add_argument('--bodies', type=int, default=20)
    ap.add_argument('--markers', type=int, default=50)
    ap.add_argument('--start-frame', type=int, default=1)
    ap.add_argument('--skip-every', type=int, default=0,
                    help='advance the frame counter by 2 every N frames (gaps the receiver must see)')
    ap.add_argument('--untracked-every', type=int, default=0, help='body 0 not tracked every N frames')
    ap.add_argument('--input', default='', help='.dtrack log (replayed as recorded) or c3d/trc/csv')
    ap.add_argument('--delay', type=float, default=0.0, help='seconds to wait before sending')
    args = ap.parse_args(argv)

    sock = UdpSender(args.host, args.port, interface=args.interface)
    if args.delay > 0:
        time.sleep(args.delay)
    try:
        if args.input:
            check_input_file(args.input)
        if args.input.endswith('.dtrack'):
            log = read_dtrack_log(args.input)
            times = [rt for rt, _ in log.datagrams]
            payloads = [d for _, d in log.datagrams]
            speed = args.rate / 60.0 if args.rate > 0 else 0.0  # --rate 60 replays at recorded speed
            schedule = [(t - times[0]) / speed if speed else 0.0 for t in times]
        elif args.input:
            payloads = [d.encode() for d in recording_to_datagrams(read_recording(args.input))]
            schedule = [k / args.rate if args.rate > 0 else 0.0 for k in range(len(payloads))]
    except (MocapFileError, OSError) as exc:
        print(f'dtrack_sender: {exc}', file=sys.stderr)
        return 2
    if not args.input:
        payloads, schedule = None, [k / args.rate if args.rate > 0 else 0.0 for k in range(args.frames)]

    sent = 0
    frame_number = args.start_frame
    start = time.perf_counter()
    for k, due in enumerate(schedule):
        if payloads is not None:
            data = payloads[k]
        else:
            if args.skip_every and k and k % args.skip_every == 0:
                frame_number += 1  # one frame number left out
            untracked = bool(args.untracked_every) and k % args.untracked_every == 0
            data = synthetic_frame(k, args.rate or 60.0, args.bodies, args.markers, frame_number,
                                   untracked).encode()
            frame_number += 1
        wait = start + due - time.perf_counter()
        if wait > 0:
            time.sleep(wait)
        try:
            sock.send(data)
            sent += 1
        except OSError as exc:  # e.g. nobody listening yet (ICMP port unreachable)
            print(f'dtrack_sender: frame {k}: {exc}', file=sys.stderr)
    print(f'dtrack_sender: sent {sent} datagrams in {time.perf_counter() - start:.3f} s', flush=True)
    return 0


if __name__ == '__main__':
    sys.exit(main())
