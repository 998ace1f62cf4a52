"""``clothgrasp annotate DIR [--labels OUT] [--port N]``: label frames in a local web page."""

from __future__ import annotations

import sys

from ..annotate.frames import FrameStore
from ..annotate.server import is_loopback, make_server
from ._common import add_config_arguments, check_at_least, detector_from_args

HELP = "label frames (garment mask, class, key part, grasp points) in a local web page"


def register(p):
    p.add_argument("folder", metavar="DIR", help="folder of PCD frames (never written)")
    p.add_argument(
        "--labels",
        metavar="OUT",
        help="folder for NAME.json + NAME_mask.png (default: beside the frames)",
    )
    p.add_argument("--port", type=int, default=8765, metavar="N", help="port (default 8765)")
    p.add_argument(
        "--host",
        default="127.0.0.1",
        metavar="ADDR",
        help="address to listen on (default 127.0.0.1, this machine only)",
    )
    add_config_arguments(p)


def run(args) -> int:

    check_at_least(args, port=0)
    if args.port > 65535:
        raise ValueError(f"--port must be <= 65535, got {args.port}")
    store = FrameStore(args.folder, args.labels, detector_factory=lambda: detector_from_args(args))
    for bad in store.unreadable:
        print(f"skipped {bad['file']}: {bad['reason']}", file=sys.stderr)
    if not store.frames:
        raise ValueError(f"{args.folder}: no readable PCD frame")
    if not is_loopback(args.host):
        print(
            f"warning: listening on {args.host}: anyone who can reach this address can read "
            "the frames and write labels (no authentication)",
            file=sys.stderr,
        )
    try:
        server = make_server(store, args.host, args.port)
    except OSError as exc:
        raise ValueError(f"cannot listen on {args.host}:{args.port}: {exc.strerror}") from None
    host, port = server.server_address[:2]
    shown = f"[{host}]" if ":" in host else host
    p = store.progress()
    print(
        f"{p['total']} frames in {args.folder}, {p['labelled']} labelled, labels in {store.labels}"
    )
    print(f"open http://{shown}:{port}/ (Ctrl-C to stop)", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        pass
    finally:
        server.server_close()
    p = store.progress()
    print(f"{p['labelled']} of {p['total']} labelled, {p['skipped']} skipped", file=sys.stderr)
    return 0
