"""The environment-map texel limit: one setting (max_env_texels, PAINTFARM_MAX_ENV_TEXELS) that
the service hands to the tracer's validation, here and in the workers it spawns."""
import os

import numpy as np
import pytest

from service.api.app import create_app
from service.config import Settings
from tracer import SceneError, parse_scene, write_image
from tracer import constants as C


def test_the_setting_defaults_to_the_tracers_limit_and_reaches_it(monkeypatch, tmp_path):
    monkeypatch.setenv(C.MAX_ENV_TEXELS_ENV, str(C.MAX_ENV_TEXELS))  # restored afterwards
    assert Settings().max_env_texels == C.MAX_ENV_TEXELS
    create_app(Settings(max_env_texels=7, data_dir=tmp_path / "data"))
    assert os.environ[C.MAX_ENV_TEXELS_ENV] == "7"
    write_image(tmp_path / "sky.exr", np.ones((2, 4, 3), dtype=np.float32))
    with pytest.raises(SceneError) as err:
        parse_scene({"environment": {"file": "sky.exr"}}, base_dir=tmp_path)
    assert err.value.errors == ["environment.file: 'sky.exr' has 4x2 = 8 texels, more than the "
                                "limit of 7 (PAINTFARM_MAX_ENV_TEXELS)"]
