"""Previews fetched while passes land: one film version, one image.

The service encodes a job's image outside the job's lock (a landing pass must not wait behind an
encode), so the version an image is tagged with must be the one its pixels came from."""
import threading

import numpy as np

from tests.service.conftest import room, wait_job
from tracer import read_image


def test_concurrent_previews_match_their_etags(server, tmp_path):
    with server.client() as c:
        # Many small passes (1, 2, 4, ... 64 spp: nine) and small tiles: passes land while
        # viewers poll. (With 96 spp, seven passes, a slow moment of a shared host once let
        # the viewers see only one version.)
        job = c.post("/jobs", json={"scene": room(48, 36, spp=256), "tile_size": 8}).json()
        seen: dict[str, set[bytes]] = {}
        errors = []
        stop = threading.Event()

        def viewer():
            with server.client() as v:
                while not stop.is_set():
                    r = v.get(f"/jobs/{job['id']}/image.exr")
                    if r.status_code == 200:
                        seen.setdefault(r.headers["etag"], set()).add(r.content)
                    elif r.status_code != 409:  # 409: no pass has landed yet
                        errors.append(r.status_code)

        threads = [threading.Thread(target=viewer) for _ in range(3)]
        for t in threads:
            t.start()
        try:
            done = wait_job(c, job["id"])
        finally:
            stop.set()
            for t in threads:
                t.join()
        assert done["status"] == "done" and not errors
        assert all(len(images) == 1 for images in seen.values()), \
            {tag: len(images) for tag, images in seen.items() if len(images) > 1}
        assert len(seen) >= 2  # the viewers saw passes land
        final = c.get(f"/jobs/{job['id']}/image.exr")
        # The last version's bytes, where a viewer saw it, are the finished film's image.
        if final.headers["etag"] in seen:
            assert seen[final.headers["etag"]] == {final.content}
        # Versions grow with spp: a later tag's image has more samples, so differs.
        assert len(set().union(*seen.values())) == len(seen)
        p = tmp_path / "final.exr"
        p.write_bytes(final.content)
        assert np.isfinite(read_image(p)).all()
