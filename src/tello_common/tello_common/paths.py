"""Where the shared `params/` folder is, in a source checkout and in a colcon install."""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "TELLO_RACING_PARAMS"


def params_dir() -> Path:
    """Return the params/ folder.

    `$TELLO_RACING_PARAMS`, else the checkout's params/ (editable install), else
    share/tello_common/params of a colcon install.
    """
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    for parent in Path(__file__).resolve().parents:
        candidate = parent / "params"
        if (candidate / "camera").is_dir() and (candidate / "tracks").is_dir():
            return candidate
    try:
        from ament_index_python.packages import get_package_share_directory

        return Path(get_package_share_directory("tello_common")) / "params"
    except Exception as exc:  # any failure here means "not installed"
        raise FileNotFoundError(
            f"cannot find the params/ folder: set {ENV_VAR} or install tello_common"
        ) from exc


def default_camera_file() -> Path:
    return params_dir() / "camera" / "tello_960x720.yaml"


def resolve_param_path(value: str, subdir: str = "") -> Path:
    """Return a user-given path as is when it exists, else relative to params/<subdir>/.

    A bare name may leave out `.yaml` (`--track three_gates`), as the README's examples do.
    """
    path = Path(value).expanduser()
    if path.exists() or path.is_absolute():
        return path
    installed = params_dir() / subdir / value
    if not installed.exists() and not installed.suffix:
        with_suffix = installed.with_name(installed.name + ".yaml")
        if with_suffix.exists():
            return with_suffix
    return installed
