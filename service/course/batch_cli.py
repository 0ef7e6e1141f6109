"""`paintfarm batch SUBMISSIONS -o OUT_DIR`: a course's submissions rendered with a report.

Without --server the batch runs here: a job manager and a batch manager over local worker
processes, exactly the code the service runs, with its state in a temporary folder. With --server
it is uploaded to a running service and the outputs are downloaded when it is done.
Exit status: 0 when the batch ran, whatever its submissions did; 2 when it could not run.
"""
from __future__ import annotations

import io
import shutil
import sys
import tempfile
import time
import zipfile
from pathlib import Path

#: Status words in the progress bar's counts, in this order.
BAR_COUNTS = ("done", "invalid", "failed", "canceled")


def _options(args):
    from pydantic import ValidationError

    from service.course.batches import BatchOptions
    from service.errors import validation_lines
    fields = {"spp": args.spp, "time_limit_s": args.time_limit_s, "target_error": args.target_error,
              "seed": args.seed, "priority": args.priority, "pass_flip": args.pass_flip,
              "name": args.name or Path(args.submissions).stem, "tile_size": args.tile_size,
              "size": f"{args.size[0]}x{args.size[1]}" if args.size else None}
    try:
        options = BatchOptions(**{k: v for k, v in fields.items() if v is not None})
    except ValidationError as err:
        _fail([f"--{line.replace('_', '-')}" for line in validation_lines(err.errors())])
    if getattr(args, "assignment", None):
        from service.course.assignment import AssignmentError, load_assignment
        try:
            assignment, base = load_assignment(args.assignment)
        except AssignmentError as err:
            _fail([f"--assignment: {e}" for e in err.errors])
        if args.name is None and assignment.name:
            options = options.model_copy(update={"name": None})
        options = options.with_assignment(assignment)
        ref = assignment.reference
        if ref and ref.file:
            args.reference = str(base / ref.file)
        if ref and ref.scene is not None:
            if isinstance(ref.scene, dict):
                # An inline reference scene: written beside nothing, read once by load_scene.
                import atexit
                import json
                import os
                import tempfile as _tmp
                f = _tmp.NamedTemporaryFile("w", suffix=".json", delete=False)
                json.dump(ref.scene, f)
                f.close()
                atexit.register(os.unlink, f.name)
                args.reference_scene = f.name
            else:
                args.reference_scene = str(base / ref.scene)
    return options


class StopSignal(SystemExit):
    """SIGTERM arrived: raised in the main thread so the `finally` blocks stop the pools and
    remove the temporary state; service.cli.main then exits at once with 128 + the signal
    (the interpreter's own teardown of numba's modules takes seconds)."""


def stop_on_sigterm() -> None:
    """SIGTERM ends the command as Ctrl-C does, cleanup included (the processes would die with
    this one anyway: workers.lifeline)."""
    import signal

    def stop(signum, frame):
        raise StopSignal(128 + signum)

    signal.signal(signal.SIGTERM, stop)


def _fail(lines: list[str]):
    print("paintfarm batch: cannot run the batch:", file=sys.stderr)
    for line in lines:
        print(f"  {line}", file=sys.stderr)
    sys.exit(2)


def _summary(counts: dict, seconds: float, out: Path) -> str:
    parts = ", ".join(f"{counts.get(k, 0)} {k}" for k in BAR_COUNTS)
    total = sum(counts.get(k, 0) for k in (*BAR_COUNTS, "queued", "running"))
    return f"batch: {total} submissions: {parts} in {seconds:.1f} s; report in {out}"


def cmd_batch(args) -> None:
    from tqdm import tqdm

    options = _options(args)
    source = Path(args.submissions)
    out = Path(args.output)
    if args.reference and args.reference_scene:
        _fail(["--reference and --reference-scene: give one of them"])
    if args.server:
        return _remote(args, options, source, out)
    if not source.exists():  # before the imports and the workers: an answer at once
        _fail([f"SUBMISSIONS: {source} does not exist"])

    from tracer import SceneError, load_scene
    from workers import LocalPool, lifeline
    from workers.lifeline import STOP_GRACE_S as LOCAL_STOP_GRACE_S

    from service.course.batches import BatchManager
    from service.config import Settings
    from service.jobs.manager import JobManager
    from service.jobs.store import Store
    from service.course.submissions import BatchInputError

    lifeline.fork_server_from_here()  # before a scene loads Embree or a store opens
    reference_scene = None
    if args.reference_scene:
        try:
            reference_scene = load_scene(args.reference_scene)
        except SceneError as err:
            _fail([f"--reference-scene: {e}" for e in err.errors])
    if args.reference and not Path(args.reference).is_file():
        _fail([f"--reference: {args.reference} is not a file"])
    stop_on_sigterm()
    state = Path(tempfile.mkdtemp(prefix="paintfarm-batch-"))
    settings = Settings.from_env(data_dir=state, workers=args.workers, prewarm=False)
    pool = LocalPool(settings.workers, nice=settings.worker_nice)
    store = Store(state)
    jobs = JobManager(settings, pool, store)
    batches = BatchManager(settings, jobs, store)
    t0 = time.perf_counter()
    try:
        if out.exists():
            shutil.rmtree(out)
        try:
            batch = batches.create(source, options, out_dir=out,
                                   reference_file=Path(args.reference) if args.reference else None,
                                   reference_scene=reference_scene)
        except BatchInputError as err:
            _fail(err.errors)
        from service.course.report import counts
        with tqdm(total=len(batch.record.rows), unit="submission", desc="batch",
                  disable=args.quiet) as bar:
            def show(b):
                c = counts(b.record.rows)
                bar.n = len(b.record.written)
                bar.set_postfix_str(" ".join(f"{k} {c[k]}" for k in BAR_COUNTS), refresh=False)
                bar.refresh()
            batches.wait(batch.id, on_change=show)
        batches.report_files(batch.id)
        print(_summary(counts(batch.record.rows), time.perf_counter() - t0, out))
    finally:  # one deadline for all of it, as the service's (settings.stop_deadline_s)
        deadline = time.monotonic() + settings.stop_deadline_s
        batches.shutdown(0.1)
        jobs.shutdown(max(0.0, deadline - time.monotonic()) * 0.6)
        pool.shutdown(min(max(0.0, deadline - time.monotonic()), LOCAL_STOP_GRACE_S))
        store.close()
        shutil.rmtree(state, ignore_errors=True)


def _zip_folder(folder: Path) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        for path in sorted(folder.rglob("*")):
            if path.is_file() and not path.is_symlink():
                zf.write(path, path.relative_to(folder).as_posix())
    return buf.getvalue()


def _remote(args, options, source: Path, out: Path) -> None:
    """Upload to a running service, follow the batch, download results.zip into out."""
    import httpx
    from tqdm import tqdm

    from service.course.submissions import unsafe_name
    if args.reference or args.reference_scene:
        _fail(["--reference/--reference-scene: with --server, render the reference as a job and "
               "give its id as the batch option reference_job (POST /batches)"])
    assignment = options.assignment
    if source.is_dir():
        payload = _zip_folder(source)
    elif source.is_file():
        payload = source.read_bytes()
    else:
        _fail([f"SUBMISSIONS: {source} does not exist"])
    form = {k: str(v) for k, v in options.model_dump(exclude_none=True,
                                                     exclude={"assignment"}).items()}
    if assignment is not None:
        form["assignment"] = assignment.model_dump_json(exclude_none=True)
    t0 = time.perf_counter()
    headers = {"Authorization": f"Bearer {args.token}"} if getattr(args, "token", None) else {}
    with httpx.Client(base_url=args.server, timeout=120, headers=headers) as client:
        try:
            r = client.post("/batches", data=form, files={"file": ("submissions.zip", payload,
                                                                   "application/zip")})
        except httpx.HTTPError as err:
            _fail([f"--server: {args.server}: {err}"])
        if r.status_code != 202:
            _fail([f"rejected ({r.status_code}):", *r.json().get("errors", [r.text])])
        batch = r.json()
        print(f"batch {batch['id']}: {args.server.rstrip('/')}{r.headers['location']}")
        with tqdm(total=len(batch["submissions"]), unit="submission", desc="batch",
                  disable=args.quiet) as bar:
            while batch["status"] not in ("done", "canceled"):
                time.sleep(0.5)
                batch = client.get(f"/batches/{batch['id']}").json()
                c = batch["counts"]
                bar.n = sum(c[k] for k in BAR_COUNTS)
                bar.set_postfix_str(" ".join(f"{k} {c[k]}" for k in BAR_COUNTS), refresh=False)
                bar.refresh()
        results = client.get(f"/batches/{batch['id']}/results.zip")
        results.raise_for_status()
    if out.exists():
        shutil.rmtree(out)
    out.mkdir(parents=True)
    with zipfile.ZipFile(io.BytesIO(results.content)) as zf:
        for info in zf.infolist():
            parts = tuple(info.filename.split("/"))
            if info.filename.startswith("/") or unsafe_name(parts):
                continue  # never write outside out, whoever sent the zip
            target = out.joinpath(*parts)
            target.parent.mkdir(parents=True, exist_ok=True)
            target.write_bytes(zf.read(info))
    print(_summary(batch["counts"], time.perf_counter() - t0, out))


def cmd_compare(args) -> None:
    """relMSE, FLIP and PSNR of one image against another: how a batch grades, for one pair."""
    from service.course import grading
    try:
        reference = grading.load_reference(args.reference)
        image = grading.load_reference(args.image)
    except grading.ReferenceImageError as err:
        _fail([str(err)])
    g = grading.grade(image, reference)
    print(f"relmse {g.relmse:.6g}  flip {g.flip:.6g}  psnr {g.psnr:.2f} dB" +
          (f"  ({g.note})" if g.note else ""))


def cmd_regrade(args) -> None:
    """Score a finished batch's output folder again under a new assignment and/or reference,
    rendering nothing; prints whose score moved."""
    from service.course import grading
    from service.course.assignment import AssignmentError, load_assignment, shorthand
    from service.course.regrade import regrade_folder
    out = Path(args.output_dir)
    if not (out / "report.json").is_file():
        _fail([f"OUT_DIR: {out} holds no report.json (the output folder of paintfarm batch)"])
    if args.assignment:
        try:
            assignment, _ = load_assignment(args.assignment)
        except AssignmentError as err:
            _fail([f"--assignment: {e}" for e in err.errors])
    else:
        assignment = shorthand(with_reference=True, pass_flip=args.pass_flip)
    reference = None
    if args.reference:
        try:
            reference = grading.load_reference(args.reference)
        except grading.ReferenceImageError as err:
            _fail([f"--reference: {err}"])
    moved = regrade_folder(out, assignment, reference)
    print(f"regrade: {len(moved)} scores moved; table in {out / 'moved.csv'}")
    for m in moved:
        print(f"  {m.student}: {m.old if m.old is not None else '-'} -> "
              f"{m.new if m.new is not None else '-'} ({m.change:+g})")


def cmd_autograder(args) -> None:
    from service.course.assignment import AssignmentError
    from service.course.autograder import build_gradescope_zip, build_prairielearn
    try:
        if args.platform == "prairielearn":
            names = build_prairielearn(args.assignment, args.output, server=args.server,
                                       token=args.token)
            print(f"autograder: {args.output}/ ({', '.join(names)}): the question's tests/ "
                  f"folder; entrypoint /grade/tests/run.sh")
            return
        names = build_gradescope_zip(args.assignment, args.output, server=args.server,
                                     token=args.token, package=args.package)
    except AssignmentError as err:
        _fail([f"ASSIGNMENT: {e}" for e in err.errors])
    print(f"autograder: {args.output} ({', '.join(names)}): upload it as the assignment's "
          f"autograder on Gradescope")


def add_parser(sub, scene_size_type) -> None:
    r = sub.add_parser("regrade", help="score a finished batch again (new assignment, thresholds "
                                       "or reference) without rendering")
    r.add_argument("output_dir", help="OUT_DIR of paintfarm batch (rewritten in place)")
    r.add_argument("--assignment", help="the new ASSIGNMENT.toml or .json")
    r.add_argument("--reference", help="a new REF.exr: every image graded against it again")
    r.add_argument("--pass-flip", type=float, dest="pass_flip",
                   help="without --assignment: the flags' shorthand with this threshold")
    r.set_defaults(func=cmd_regrade)

    a = sub.add_parser("autograder", help="build an autograder zip for a course platform")
    platforms = a.add_subparsers(dest="platform", required=True)
    g = platforms.add_parser("gradescope", help="Gradescope's setup.sh + run_autograder zip")
    g.add_argument("assignment", help="ASSIGNMENT.toml or .json")
    g.add_argument("-o", "--output", default="autograder.zip")
    g.add_argument("--server", help="grade on this paintfarm service instead of locally")
    g.add_argument("--token", help="with --server: a staff token (kept in the zip)")
    g.add_argument("--package", default="paintfarm",
                   help="what setup.sh pip-installs (a version, a git URL or a wheel URL)")
    g.set_defaults(func=cmd_autograder)
    pl = platforms.add_parser("prairielearn", help="PrairieLearn's external grader: a question's "
                                                   "tests/ folder with run.sh")
    pl.add_argument("assignment", help="ASSIGNMENT.toml or .json")
    pl.add_argument("-o", "--output", default="tests", help="the folder to write (the question's tests/)")
    pl.add_argument("--server", help="grade on this paintfarm service instead of locally")
    pl.add_argument("--token", help="with --server: a staff token (kept in the folder)")
    pl.set_defaults(func=cmd_autograder)

    c = sub.add_parser("compare", help="grade one image against a reference (relMSE, FLIP, PSNR)")
    c.add_argument("image", help="IMAGE.exr")
    c.add_argument("reference", help="REF.exr")
    c.set_defaults(func=cmd_compare)

    b = sub.add_parser("batch", help="render a course's submissions (a folder or .zip) with a report")
    b.add_argument("submissions", help="a folder or .zip: <student>.json files or <student>/ folders")
    b.add_argument("-o", "--output", required=True, help="output folder (replaced)")
    b.add_argument("--spp", type=int, help="cap on each scene's samples per pixel")
    b.add_argument("--time-limit-s", type=float, dest="time_limit_s",
                   help="budget per submission in core-seconds (its own tiles' CPU time)")
    b.add_argument("--size", type=scene_size_type, help="WxH cap: larger images render at the largest size that fits")
    b.add_argument("--target-error", type=float, dest="target_error")
    b.add_argument("--seed", type=int, help="batch seed (default 0); each submission's derives from it")
    b.add_argument("--priority", type=int, help="job priority of the submissions (default -1)")
    b.add_argument("--tile-size", type=int, dest="tile_size")
    b.add_argument("--workers", type=int, help="local worker processes (default: all cores)")
    b.add_argument("--reference", help="REF.exr: grade every image against it")
    b.add_argument("--reference-scene", help="SCENE.json: render it once at high spp as the reference")
    b.add_argument("--pass-flip", type=float, dest="pass_flip",
                   help="FLIP at or below which a submission 'matches the reference'")
    b.add_argument("--name", help="the batch's name in the report")
    b.add_argument("--assignment", help="ASSIGNMENT.toml or .json: budget, reference and weighted "
                                        "tests (docs/batches.md); replaces the budget flags")
    b.add_argument("--server", help="URL of a running service: run the batch there")
    b.add_argument("--token", help="with --server: a staff token (Authorization: Bearer)")
    b.add_argument("--quiet", action="store_true", help="no progress bar")
    b.set_defaults(func=cmd_batch)
