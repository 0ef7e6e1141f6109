"""The `paintfarm` command: render | bench | warm | serve | submit | batch | compare | token |
convergence."""
from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from pathlib import Path


def _size(text: str) -> tuple[int, int]:
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError("--size: must be WIDTHxHEIGHT, e.g. 512x512") from None
    return w, h


def _load(args):
    """The scene with the command line's overrides applied (validated again after them)."""
    from tracer import SceneError, load_scene, parse_scene, scene_path
    try:
        scene = load_scene(args.scene)
        data = scene.model_dump(mode="json")
        r = data["render"]
        if getattr(args, "spp", None) is not None:
            r["spp"] = args.spp
        if getattr(args, "size", None) is not None:
            r["width"], r["height"] = args.size
        if getattr(args, "seed", None) is not None:
            r["seed"] = args.seed
        return parse_scene(data, base_dir=scene_path(args.scene).resolve().parent)
    except SceneError as err:
        sys.exit("invalid scene:\n  " + "\n  ".join(err.errors))


def _workers(n: int | None) -> int:
    return n if n else (os.cpu_count() or 1)


def _tile_size(args) -> int:
    """--tile-size, or the tracer's default. Looked up here, not as the parser's default: the
    parser is built for every command, and importing tracer (numba) costs about 0.6 s that
    `paintfarm token` has no use for."""
    from tracer.constants import DEFAULT_TILE_SIZE
    return DEFAULT_TILE_SIZE if args.tile_size is None else args.tile_size


def cmd_render(args) -> None:
    from tqdm import tqdm

    from tracer import compile_scene, pass_schedule, tile_grid, warm_up, write_image
    from tracer.specialise import UNIVERSAL, rendering_variant, universal_first
    from workers import LocalPool, lifeline
    from workers.compiler import KernelCompiler
    from workers.farm import render_progressive, warm_pool
    args.tile_size = _tile_size(args)
    lifeline.fork_server_from_here()  # before compile_scene loads Embree (workers.lifeline)

    scene = _load(args)
    compiled = compile_scene(scene)
    if args.pixel is not None:
        from tracer import replay
        try:
            print(replay(compiled, *args.pixel, args.sample or 0).format())
        except ValueError as err:
            sys.exit(f"--pixel/--sample: {err}")
        return
    for w in compiled.warnings:
        print(f"warning: {w}", file=sys.stderr)
    from service.course.batch_cli import stop_on_sigterm
    stop_on_sigterm()
    pool = LocalPool(_workers(args.workers))
    schedule = pass_schedule(compiled.spp)
    independent = scene.render.independent_samples
    curve = []

    def record(film, seconds) -> bool:
        curve.append((seconds, film.spp_done, *film.estimated_errors(independent)))
        return False

    compiler = None
    try:
        t0 = time.perf_counter()
        variant = rendering_variant(compiled.features)
        on_universal = variant == UNIVERSAL
        if on_universal and not universal_first():
            # The scene's own kernel is not compiled yet, the universal one is: render on it
            # (the same bits) while a compile process makes the scene's own, which the workers
            # take up once it is on disk.
            compiler = KernelCompiler(processes=1)
            compiler.ensure(compiled)
        warm_up(compiled, variant)  # loads it from the disk cache (or compiles it here)
        warm_pool(pool, compiled)
        compile_s = time.perf_counter() - t0
        tiles = tile_grid(compiled.width, compiled.height, args.tile_size)
        t0 = time.perf_counter()
        with tqdm(total=len(tiles) * len(schedule), unit="tile", desc="render",
                  disable=args.quiet) as bar:
            film = render_progressive(compiled, pool, args.tile_size, schedule, on_pass=record,
                                      on_tile=lambda r: bar.update(), adaptive=args.adaptive,
                                      independent_samples=independent)
        seconds = time.perf_counter() - t0
    finally:
        pool.shutdown()
        if compiler is not None:
            compiler.shutdown()  # an unfinished compile leaves nothing behind
    write_image(args.output, film.image(), args.exposure)
    samples = film.samples
    print(f"wrote {args.output}: {compiled.width}x{compiled.height}, {compiled.spp} spp, "
          f"{pool.size} workers")
    print(f"time {seconds:.2f} s (+{compile_s:.2f} s kernel load), {samples / seconds:,.0f} samples/s, "
          f"{film.rays / seconds:,.0f} rays/s, invalid samples {film.invalid}")
    if compiler is not None:
        print("rendered on the universal kernel while the scene's own compiled (the same bits; "
              "`paintfarm warm` says more)")
    elif on_universal:
        print("rendered on the universal kernel (PAINTFARM_UNIVERSAL_FIRST)")
    print("convergence (estimated from the film's own variance):")
    print(f"  {'elapsed_s':>9}  {'spp':>6}  {'relmse':>10}  {'rmse':>10}")
    for el, spp, rel, rmse in curve:
        if math.isfinite(rel):
            print(f"  {el:9.3f}  {spp:6d}  {rel:10.4g}  {rmse:10.4g}")
        else:  # one sample, or one per half: no variance to estimate yet
            print(f"  {el:9.3f}  {spp:6d}  {'-':>10}  {'-':>10}")
    for x, y, s in film.invalid_samples:
        print(f"  invalid sample at pixel ({x}, {y}), sample {s}: replay with "
              f"paintfarm render ... --pixel {x},{y} --sample {s}")


def cmd_warm(args) -> None:
    """Compile the universal kernel and the built-in scenes' own kernels into the disk cache, in
    processes of their own, all at once. Afterwards every scene's first image comes in seconds:
    one whose own kernel is not compiled renders on the universal one meanwhile."""
    from tracer import DEFAULT_SCENE, builtin_scenes, compile_scene, load_scene
    from tracer.specialise import UNIVERSAL
    from workers.compiler import KernelCompiler
    names = sorted(builtin_scenes(), key=lambda n: n != DEFAULT_SCENE)
    room = compile_scene(load_scene(DEFAULT_SCENE))
    # The universal kernel first: it is the longest compile and serves every scene.
    asked = [("the universal kernel", room, UNIVERSAL)]
    if not args.universal_only:
        asked += [(name, compile_scene(load_scene(name)), None) for name in names]
    compiler = KernelCompiler(processes=args.processes)
    t0 = time.perf_counter()
    try:
        futures = [(label, compiler.ensure(scene, variant)) for label, scene, variant in asked]
        for label, future in futures:
            seconds = future.result()
            state = f"compiled in {seconds:.1f} s" if seconds else "in the disk cache already"
            print(f"{label}: {state} ({time.perf_counter() - t0:.1f} s)", flush=True)
    finally:
        compiler.shutdown()


def cmd_bench(args) -> None:
    from tracer import compile_scene, warm_up
    from workers import LocalPool
    from workers.farm import render_image, warm_pool
    args.tile_size = _tile_size(args)

    scene = _load(args)
    compiled = compile_scene(scene)
    t0 = time.perf_counter()
    warm_up(compiled)  # compiles in this process (or loads from the disk cache)
    compile_s = time.perf_counter() - t0
    pool = LocalPool(_workers(args.workers))
    try:
        warm_pool(pool, compiled)
        t0 = time.perf_counter()
        film = render_image(compiled, pool, args.tile_size)
        seconds = time.perf_counter() - t0
    finally:
        pool.shutdown()
    out = {"scene": scene.name, "width": compiled.width, "height": compiled.height,
           "spp": compiled.spp, "workers": pool.size, "seconds": round(seconds, 4),
           "samples_per_s": round(film.samples / seconds), "rays_per_s": round(film.rays / seconds),
           "rays_per_sample": round(film.rays / film.samples, 3), "compile_s": round(compile_s, 3),
           "triangles": ("embree" if compiled.features.embree else "bvh") if compiled.features.triangles else "",
           "machine": f"{platform.machine()} {os.cpu_count()} cores"}
    if args.json:
        print(json.dumps(out))
    else:
        for k, v in out.items():
            print(f"{k:16s} {v}")


def cmd_serve(args) -> None:
    import uvicorn

    from service.api.app import create_app
    from service.api import runtime
    from service.config import Settings

    from service.jobs.store import Store, StoreDamaged
    from workers import lifeline

    settings = Settings.from_env(host=args.host, port=args.port, workers=args.workers,
                                 data_dir=args.data_dir, scheduler=args.scheduler)
    try:  # a damaged database: one clear message and exit 2, not a traceback per restart
        Store(settings.data_dir).close()
    except StoreDamaged as err:
        print(f"paintfarm serve: cannot start: {err}", file=sys.stderr)
        sys.exit(2)
    # The workers' fork server, forked from this process while it is one thread and holds no
    # database (workers.lifeline): it skips importing what this process has imported already.
    lifeline.fork_server_from_here()
    runtime.install()  # GIL switch interval, garbage-collector pauses
    # SIGTERM/SIGINT: uvicorn stops accepting, gives open connections (event streams)
    # stop_connections_s, then the app's lifespan stops jobs and pools (settings.stop_deadline_s).
    try:
        uvicorn.run(create_app(settings), host=settings.host, port=settings.port,
                    log_level=args.log_level, timeout_graceful_shutdown=settings.stop_connections_s)
    except KeyboardInterrupt:  # uvicorn raises the SIGINT it stopped on again: stopped cleanly
        pass


def cmd_submit(args) -> None:
    import httpx
    from tqdm import tqdm

    from tracer import SceneError, inline_meshes, load_scene

    from service.jobs.job_files import referenced

    try:
        loaded = load_scene(args.scene)
    except SceneError as err:
        sys.exit("invalid scene:\n  " + "\n  ".join(err.errors))
    options = {key: getattr(args, key) for key in ("priority", "time_limit_s", "target_error",
                                                    "name", "tile_size", "adaptive")
               if getattr(args, key) is not None}
    path = Path(args.scene) if args.scene else None
    names = sorted(referenced(loaded)) if path is not None and path.is_file() else []
    headers = {"Authorization": f"Bearer {args.token}"} if args.token else {}
    with httpx.Client(base_url=args.server, timeout=30, headers=headers) as client:
        if names:  # a scene with files (meshes, images, a sky): it goes up with them, multipart
            folder = path.resolve().parent
            parts = [("scene", (path.name, path.read_bytes(), "application/json"))]
            parts += [("files", (n, (folder / n).read_bytes(), "application/octet-stream"))
                      for n in names]
            r = client.post("/jobs", files=parts, data={k: json.dumps(v) if isinstance(v, bool)
                                                         else str(v) for k, v in options.items()})
        else:  # a built-in scene: its meshes inline, as JSON
            r = client.post("/jobs", json={"scene": inline_meshes(loaded), **options})
        if r.status_code != 202:
            sys.exit(f"rejected ({r.status_code}):\n  " + "\n  ".join(r.json().get("errors", [r.text])))
        job = r.json()
        print(f"job {job['id']} {job['status']}: {args.server.rstrip('/')}{r.headers['location']}")
        if not (args.wait or args.output):
            return
        with tqdm(total=1.0, unit="", bar_format="{l_bar}{bar}| {postfix}", disable=args.quiet) as bar:
            while job["status"] in ("queued", "running"):
                time.sleep(0.5)
                job = client.get(f"/jobs/{job['id']}").json()
                bar.n = round(job["progress"]["fraction"], 4)
                bar.set_postfix_str(f"{job['progress']['spp_done']}/{job['progress']['spp_target']} spp")
        print(f"job {job['id']} {job['status']} ({job['stop_reason']}) in {job['elapsed_s']:.2f} s")
        if job["status"] != "done":
            sys.exit(job.get("error") or job["status"])
        if args.output:
            fmt = "exr" if args.output.lower().endswith(".exr") else "png"
            img = client.get(f"/jobs/{job['id']}/image.{fmt}")
            img.raise_for_status()
            with open(args.output, "wb") as f:
                f.write(img.content)
            print(f"wrote {args.output}")


def _token_store(args):
    from service.auth.tokens import TokenStore
    from service.config import Settings
    return TokenStore(args.data_dir or Settings.from_env().data_dir)


def cmd_token(args) -> None:
    from service.auth.tokens import Role
    store = _token_store(args)
    if args.action == "add":
        from service.auth.quotas import LIMIT_NAMES
        limits = {k: getattr(args, k) for k in LIMIT_NAMES if getattr(args, k, None) is not None}
        try:
            token = store.add(args.name, Role(args.role), limits)
        except ValueError as err:
            sys.exit(str(err))
        print(token)
        print(f"token for {args.name!r} ({args.role}) saved as a hash in {store.path}; "
              "it is shown only now", file=sys.stderr)
    elif args.action == "list":
        for e in store.list():
            when = time.strftime("%Y-%m-%d %H:%M", time.localtime(e["created_at"]))
            extra = " ".join(f"{k}={v}" for k, v in e.get("limits", {}).items())
            print(f"{e['name']}\t{e['role']}\t{when}\t{extra}".rstrip())
    elif not store.revoke(args.name):
        sys.exit(f"NAME: no token named {args.name!r}")


def cmd_convergence(args) -> None:
    from service.jobs.convergence import run, table, write_outputs
    from service.jobs.convergence import CONFIGS
    args.tile_size = _tile_size(args)
    configs = [c for c in CONFIGS if args.configs == "all" or c[0].split(" ")[0].rstrip(":") in
               args.configs.split(",")]
    curves = run(args.scene, args.reference, args.reference_variance, args.workers or 2,
                 args.seconds, args.tile_size, args.max_spp, configs)
    write_outputs(curves, args.output_dir, args.workers or 2)
    print(table(curves, args.workers or 2))
    print(f"wrote {args.output_dir}/convergence.csv, convergence.md, convergence.png")


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="paintfarm", description="A render job service for path tracing.")
    sub = p.add_subparsers(dest="command", required=True)

    def scene_args(sp):
        sp.add_argument("scene", nargs="?", default=None,
                        help="scene JSON file or built-in name (default: the smallpaint room)")
        sp.add_argument("--spp", type=int, help="samples per pixel")
        sp.add_argument("--size", type=_size, help="WIDTHxHEIGHT")
        sp.add_argument("--seed", type=int)
        sp.add_argument("--workers", type=int, default=None, help="worker processes (default: all cores)")
        sp.add_argument("--tile-size", type=int, help="tile edge in pixels (default: the tracer's)")

    r = sub.add_parser("render", help="render a scene to EXR (linear) or PNG (display)")
    scene_args(r)
    r.add_argument("-o", "--output", default="out.png", help="OUT.exr or OUT.png")
    r.add_argument("--exposure", type=float, default=0.0, help="PNG exposure in stops")
    r.add_argument("--quiet", action="store_true", help="no progress bar")
    r.add_argument("--pixel", type=lambda s: tuple(int(v) for v in s.split(",")),
                   help="X,Y: trace one sample of this pixel and print its path")
    r.add_argument("--sample", type=int, help="the sample index for --pixel (default 0)")
    r.add_argument("--adaptive", action="store_true",
                   help="allocate each pass's samples over the tiles where the error is")
    r.set_defaults(func=cmd_render)

    b = sub.add_parser("bench", help="measure samples/s and rays/s")
    scene_args(b)
    b.add_argument("--json", action="store_true", help="print one JSON object")
    b.set_defaults(func=cmd_bench)

    w = sub.add_parser("warm", help="compile the kernels ahead of the first render: the universal "
                       "one (any scene's first image in seconds) and the built-in scenes'")
    w.add_argument("--universal-only", action="store_true", help="only the universal kernel")
    w.add_argument("--processes", type=int, default=None,
                   help="compile processes at once (default: one per core, and one more)")
    w.set_defaults(func=cmd_warm)

    cv = sub.add_parser("convergence", help="error against run time, per configuration")
    cv.add_argument("scene", nargs="?", default=None)
    cv.add_argument("--reference", required=True, help="REF.exr or REF.npy (linear, same size)")
    cv.add_argument("--reference-variance", help="REF.var.npy: the reference's own variance")
    cv.add_argument("--workers", type=int, default=2)
    cv.add_argument("--seconds", type=float, default=20.0, help="time budget per configuration")
    cv.add_argument("--max-spp", type=int, default=4096)
    cv.add_argument("--tile-size", type=int, help="tile edge in pixels (default: the tracer's)")
    cv.add_argument("-o", "--output-dir", default="convergence")
    cv.add_argument("--configs", default="all",
                    help="comma list of: lecture, default, adaptive, sampler, uniform, path (or all)")
    cv.set_defaults(func=cmd_convergence)

    sv = sub.add_parser("serve", help="run the HTTP render service")
    sv.add_argument("--host", default=None, help="default 127.0.0.1")
    sv.add_argument("--port", type=int, default=None, help="default 8000")
    sv.add_argument("--workers", type=int, default=None, help="local worker processes (default: all cores)")
    sv.add_argument("--data-dir", default=None, help="SQLite and job files (default ./paintfarm-data)")
    sv.add_argument("--scheduler", default=None, help="tcp://HOST:PORT of a Dask scheduler")
    sv.add_argument("--log-level", default="info")
    sv.set_defaults(func=cmd_serve)

    from service.course.batch_cli import add_parser as add_batch_parser
    add_batch_parser(sub, _size)

    tk = sub.add_parser("token", help="API tokens: add, list, revoke (auth is on once one exists)")
    tk_sub = tk.add_subparsers(dest="action", required=True)
    ta = tk_sub.add_parser("add", help="make a token for NAME (replacing its old one); prints it")
    ta.add_argument("name")
    ta.add_argument("--role", choices=["student", "staff"], required=True)
    ta.add_argument("--max-active-jobs", type=int, help="this token's own quota (default: setting)")
    ta.add_argument("--max-pixel-samples", type=int)
    ta.add_argument("--core-seconds-per-day", type=float)
    ta.add_argument("--requests-per-s", type=float)
    ta.add_argument("--request-burst", type=int)
    tl = tk_sub.add_parser("list", help="names, roles, dates (never the tokens)")
    tr = tk_sub.add_parser("revoke", help="remove NAME's token")
    tr.add_argument("name")
    for t in (ta, tl, tr):
        t.add_argument("--data-dir", default=None, help="the service's data dir "
                       "(default PAINTFARM_DATA_DIR or ./paintfarm-data)")
        t.set_defaults(func=cmd_token)

    sb = sub.add_parser("submit", help="submit a scene to a running service")
    sb.add_argument("scene", nargs="?", default=None)
    sb.add_argument("--server", default="http://127.0.0.1:8000")
    sb.add_argument("--wait", action="store_true", help="show progress until the job ends")
    sb.add_argument("-o", "--output", help="fetch the final image to OUT.png or OUT.exr (implies --wait)")
    sb.add_argument("--priority", type=int)
    sb.add_argument("--time-limit-s", type=float, dest="time_limit_s")
    sb.add_argument("--target-error", type=float, dest="target_error")
    sb.add_argument("--tile-size", type=int, dest="tile_size")
    sb.add_argument("--adaptive", action=argparse.BooleanOptionalAction, default=None,
                    help="allocate samples where the error is (default: on with --time-limit-s "
                    "or --target-error)")
    sb.add_argument("--name")
    sb.add_argument("--quiet", action="store_true")
    sb.add_argument("--token", default=os.environ.get("PAINTFARM_TOKEN"),
                    help="API token (default: $PAINTFARM_TOKEN)")
    sb.set_defaults(func=cmd_submit)
    return p


def main(argv: list[str] | None = None) -> None:
    from service.course.batch_cli import StopSignal
    args = build_parser().parse_args(argv)
    try:
        args.func(args)
    except StopSignal as stop:  # cleaned up already: skip the slow interpreter teardown
        sys.stdout.flush()
        sys.stderr.flush()
        os._exit(stop.code)


if __name__ == "__main__":
    main()
