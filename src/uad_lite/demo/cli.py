"""``uad-lite serve``: the demo page and its JSON API on this machine."""

from __future__ import annotations

from pathlib import Path

from ..errors import UADError


def add_parser(sub) -> None:
    s = sub.add_parser("serve", help="a local web page: upload a photo, type instructions, see the maps")
    s.add_argument("--host", default="127.0.0.1",
                   help="address to listen on (default: 127.0.0.1, reachable from this machine only)")
    s.add_argument("--port", type=int, default=7860, help="port (default: 7860; 0 picks a free one)")
    s.add_argument("--bundle", type=Path, help="bundle folder (default: the default bundle)")
    s.add_argument("--threads", type=int, help="onnxruntime threads (default: all CPUs)")
    s.add_argument("--cache-images", type=int, default=8, help="images whose features are kept (default: 8)")
    s.add_argument("--max-upload-mb", type=float, default=20.0, help="largest upload in MB (default: 20)")
    s.add_argument("--max-megapixels", type=float, default=40.0, help="largest image in megapixels (default: 40)")
    s.add_argument("--verbose", action="store_true", help="log every request")
    s.set_defaults(func=_serve)


def _serve(args) -> int:
    from ..runtime import load
    from .server import Demo, DemoServer, Limits

    for name in ("threads", "cache_images", "max_upload_mb", "max_megapixels"):
        value = getattr(args, name)
        if value is not None and value <= 0:
            raise UADError(f"--{name.replace('_', '-')} must be positive, got {value:g}")
    if not 0 <= args.port <= 65535:
        raise UADError(f"--port must be in 0..65535, got {args.port}")
    limits = Limits(max_upload_bytes=int(args.max_upload_mb * 1e6), max_pixels=int(args.max_megapixels * 1e6),
                    cache_images=args.cache_images)
    model = load(args.bundle, num_threads=args.threads)
    server = DemoServer(Demo(model, limits), args.host, args.port, verbose=args.verbose)
    if not server.loopback:
        print(f"uad-lite serve: listening on {args.host}: anyone who can reach this port can use the model")
    print(f"uad-lite serve: {server.url} (bundle {model.bundle.name}); Ctrl-C stops", flush=True)
    try:
        server.serve_forever()
    except KeyboardInterrupt:
        print("uad-lite serve: stopped")
    finally:
        server.server_close()
    return 0
