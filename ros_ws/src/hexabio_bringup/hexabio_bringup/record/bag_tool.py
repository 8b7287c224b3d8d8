"""hexabio bag: look into a bag directory and recover an unfinished one.

``hexabio bag info DIR``: each MCAP file's intact records (complete or where it stops),
messages and log times. ``hexabio bag recover DIR``: a bag whose writer was killed (an MCAP
without summary or metadata.yaml) made complete from its intact chunks
(hexabio_bringup.record.bag_recovery); prints what was recovered and what was lost, ``--json``
the whole account. Exit 0 on success, 1 when nothing could be done.
"""
from __future__ import annotations

import argparse
import json
from pathlib import Path
import sys

from hexabio_bringup.record import bag_recovery
from hexabio_bringup.record.bag import BagError


def build_parser() -> argparse.ArgumentParser:
    """The parser of ``hexabio bag``'s actions (its description: the module's first paragraph)."""
    p = argparse.ArgumentParser(prog='hexabio bag', description=__doc__.split('\n\n')[0])
    sub = p.add_subparsers(dest='action', required=True, metavar='ACTION')
    rec = sub.add_parser('recover', help='rebuild a complete bag from an unfinished MCAP')
    rec.add_argument('bag', type=Path, help='the bag directory')
    rec.add_argument('--end-time-ns', type=int, default=None,
                     help='the log time, ns, the recording should have reached: the lost '
                          'span is reported up to it')
    rec.add_argument('--json', action='store_true', help='print the account as JSON')
    info = sub.add_parser('info', help='the intact records of each MCAP file of a bag')
    info.add_argument('bag', type=Path, help='the bag directory')
    return p


def _seconds(ns: int | None) -> str:
    return 'none' if ns is None else f'{ns * 1e-9:.3f} s'


def recover_lines(report: dict) -> list[str]:
    """A recovery's account as lines for a person.

    Parameters
    ----------
    report : dict
        bag_recovery.recover_bag's account.

    Returns
    -------
    list of str
        What was recovered (messages, topics, log times, where custom_data came from), what
        was lost (bytes, and the log time span when known), a line per scanned file, and
        the names the unfinished files are kept under.
    """
    out = [f'recovered {report["bag"]}: {report["messages"]} messages on '
           f'{len(report["topics"])} topics, log time {_seconds(report["first_log_time_ns"])}'
           f' to {_seconds(report["last_log_time_ns"])}; custom_data: '
           f'{report["custom_data_from"]}']
    lost = report['lost_log_time_ns']
    out.append(f'lost: {report["lost_bytes"]} bytes after the last intact record'
               + (f', log time {_seconds(lost[0])} to {_seconds(lost[1])} '
                  f'({report["lost_duration_s"] * 1e3:.1f} ms)' if lost else
                  ', log time span unknown (give --end-time-ns)'))
    for scan in report['scans']:
        out.append(f'  {scan["path"]}: {scan["chunks"]} chunks, {scan["messages"]} messages '
                   f'in {scan["intact_bytes"]} of {scan["bytes"]} bytes'
                   + ('' if scan['complete'] else f'; {scan["stop"]}'))
    out.append(f'the unfinished files are kept as {", ".join(report["original_files"])}')
    return out


def main(argv: list[str] | None = None) -> int:
    """``hexabio bag``: info or recover.

    Parameters
    ----------
    argv : list of str, optional
        The action and its options (default: sys.argv[1:]).

    Returns
    -------
    int
        0 on success (also when recover finds the bag complete: nothing to do); 1 when the
        bag cannot be read or recovered (BagError, OSError).
    """
    args = build_parser().parse_args(argv)

    try:
        if args.action == 'info':
            for scan in bag_recovery.scan_bag(args.bag):
                state = 'complete' if scan.complete else f'UNFINISHED ({scan.stop})'
                topics = sorted({c.topic for c in scan.channels.values()})
                print(f'{scan.path.name}: {state}; {scan.chunks} intact chunks, '
                      f'{scan.messages} messages, log time {_seconds(scan.first_ns)} to '
                      f'{_seconds(scan.last_ns)}; {scan.kept_bytes} of {scan.size} bytes '
                      f'intact; {len(topics)} topics')
            if not (args.bag / 'metadata.yaml').exists():
                print(f'{args.bag} has no metadata.yaml: run "hexabio bag recover {args.bag}"')
            return 0
        if (args.bag / 'metadata.yaml').exists():
            print(f'{args.bag} has its metadata.yaml: the bag is complete, nothing to recover')
            return 0
        report = bag_recovery.recover_bag(args.bag, args.end_time_ns)
    except (BagError, OSError) as err:
        print(f'hexabio bag {args.action}: {err}', file=sys.stderr)
        return 1
    print(json.dumps(report, indent=2) if args.json else '\n'.join(recover_lines(report)))
    return 0


if __name__ == '__main__':
    sys.exit(main())
