"""POST /jobs as multipart/form-data: a scene with its files, or a zip of the scene's folder.

The JSON POST /jobs (service.api.routes.jobs) stays exactly as it was: this route answers only
requests whose body is multipart (MultipartOnly), and the document states both bodies on the
one operation (jobs.create_job's openapi_extra). Parts:
- ``scene``: the scene JSON, a text field or a file part; with it, ``files``: one file part per
  file the scene references, each part's filename the relative path the scene uses; or
- ``archive``: one zip of the scene's folder (scene.json at its root or in one top-level folder);
- the JSON body's options (tile_size, priority, time_limit_s, target_error, adaptive, name) as
  form fields, checked by the same model (an empty field is left out).
Receiving, checking and keeping the files is service.jobs.job_files; what follows (limits,
quotas, queueing) is jobs.admit, the JSON route's own.
"""
from __future__ import annotations

import shutil

from fastapi import APIRouter, Depends, Request
from fastapi.concurrency import run_in_threadpool
from fastapi.routing import APIRoute
from pydantic import ValidationError
from starlette.datastructures import UploadFile
from starlette.routing import Match

from tracer import SceneError

from service.api.deps import CallerDep, Manager, SettingsDep, get_caller
from service.api.forms import read_form
from service.api.routes.jobs import admit
from service.api.scene_schema import parse_request_scene
from service.api.schemas import JobOptions
from service.errors import ApiError, validation_lines
from service.jobs import job_files
from service.jobs.limits import scene_errors
from service.jobs.uploads import Caps, UploadRefused

#: Form fields that are options; every other field but scene, files and archive is an error.
FORM_OPTIONS = tuple(JobOptions.model_fields)
#: Options that may be null (JSON's null, "null" in a form field).
NULLABLE = tuple(k for k, f in JobOptions.model_fields.items() if f.default is None)
#: The parts that carry the scene and its files.
FILE_FIELDS = ("scene", "files", "archive")


def _multipart(scope) -> bool:
    for key, value in scope.get("headers", ()):
        if key == b"content-type":
            return value.lower().startswith(b"multipart/form-data")
    return False


class MultipartOnly(APIRoute):
    """Matches only a multipart body, so that every other request (a JSON POST /jobs, GET /jobs)
    goes on to the routes of service.api.routes.jobs."""

    def matches(self, scope):
        if scope["type"] == "http" and not _multipart(scope):
            return Match.NONE, {}
        return super().matches(scope)


router = APIRouter(prefix="/jobs", tags=["jobs"], dependencies=[Depends(get_caller)],
                   route_class=MultipartOnly)


async def _read_form(request: Request, settings):
    # One more file than the cap, so that too many files get our error, which names the
    # setting; the scene field may be as large as a JSON body.
    return await read_form(
        request, max_files=settings.job_max_files + 2,
        max_fields=len(FORM_OPTIONS) + len(FILE_FIELDS), max_part_size=settings.max_body_bytes,
        too_many_files=f"files: more than {settings.job_max_files} files (setting "
                       "PAINTFARM_JOB_MAX_FILES)",
        too_many_fields="body: too many form fields (expected scene, files or archive, and the "
                        f"options {', '.join(FORM_OPTIONS)})",
        too_large=f"scene: larger than {settings.max_body_bytes} bytes (setting "
                  "PAINTFARM_MAX_BODY_BYTES)")


@router.post("", status_code=202, include_in_schema=False)
async def create_job_with_files(request: Request, manager: Manager, settings: SettingsDep,
                                caller: CallerDep):
    form = await _read_form(request, settings)
    try:
        unknown = sorted({k for k in form.keys() if k not in FORM_OPTIONS + FILE_FIELDS})
        if unknown:
            raise ApiError(422, *[f"{k}: unknown field" for k in unknown])
        sent = [k for k, _ in form.multi_items() if k in FORM_OPTIONS]
        twice = sorted({k for k in sent if sent.count(k) > 1})
        if twice:
            raise ApiError(422, *[f"{k}: sent more than once" for k in twice])
        values = {k: v for k, v in form.multi_items() if k in FORM_OPTIONS}
        strays = [k for k, v in values.items() if not isinstance(v, str)]
        if strays:
            raise ApiError(422, *[f"{k}: must be a form field, not a file" for k in strays])
        try:  # an empty field is left out; "null" is JSON's null where an option may be null
            options = JobOptions.model_validate(
                {k: v for k, v in values.items() if v != "" and not (v == "null" and k in NULLABLE)},
                strict=False)
        except ValidationError as err:
            raise ApiError(422, *validation_lines(err.errors())) from None
        scene = form.getlist("scene")
        files = form.getlist("files")
        archive = form.getlist("archive")
        if len(scene) > 1 or len(archive) > 1:
            raise ApiError(422, f"{'scene' if len(scene) > 1 else 'archive'}: sent more than once")
        if archive and (scene or files):
            raise ApiError(422, "archive: give either the scene with its files or one archive, "
                                "not both")
        if not archive and not scene:
            raise ApiError(422, "scene: required: the scene JSON as the part `scene` (with its "
                                "files as `files` parts), or a zip of its folder as `archive`")
        if archive and not isinstance(archive[0], UploadFile):
            raise ApiError(422, "archive: must be a file part (a zip), not a text field")
        texts = [f for f in files if not isinstance(f, UploadFile)]
        if texts:
            raise ApiError(422, "files: each must be a file part with a filename, not a text field")
        scene_raw = None
        if scene:
            scene_raw = scene[0].encode("utf-8") if isinstance(scene[0], str) \
                else await scene[0].read(settings.max_body_bytes + 1)
            if len(scene_raw) > settings.max_body_bytes:  # as large as a JSON body may be
                raise ApiError(413, f"scene: larger than {settings.max_body_bytes} bytes "
                                    "(setting PAINTFARM_MAX_BODY_BYTES)")
        return await run_in_threadpool(
            _stage_and_admit, options, scene_raw, [(f.filename or "", f.file) for f in files],
            archive[0].file if archive else None, manager, settings, caller)
    finally:
        await form.close()


def _stage_and_admit(options, scene_raw, files, archive, manager, settings, caller):
    """Stage the files under the caps, validate the scene in their folder, queue the job (the
    files then move to the job's folder). Runs in a thread: unpacking and loading images
    take time the event loop must not wait for."""
    staging = job_files.new_staging(settings.data_dir)
    try:
        try:
            if archive is not None:
                folder, scene_file = job_files.stage_archive(archive, staging,
                                                             Caps.job(settings, "archive"))
                data = job_files.scene_data(scene_file.read_bytes(), "archive: scene.json")
            else:
                folder = job_files.stage_files(files, staging, Caps.job(settings, "files"))
                scene_file = None
                data = job_files.scene_data(scene_raw, "scene")
        except UploadRefused as err:
            raise ApiError(413 if err.too_large else 422, *err.errors) from None
        try:
            scene = parse_request_scene(data, base_dir=folder)
        except SceneError as err:
            raise ApiError(422, *scene_errors(err)) from None
        extra = job_files.unreferenced_warning(folder, scene, scene_file)
        return admit(options, scene, manager, settings, caller, files=folder,
                     warnings=(extra,) if extra else ())
    finally:
        shutil.rmtree(staging, ignore_errors=True)
