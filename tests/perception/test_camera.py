"""The camera model taken from the profile at the size a source delivers."""

from __future__ import annotations

import pytest

from controller.errors import UsageError
from controller.perception.camera import CameraModel
from controller.profile import CameraProfile

CALIBRATED = CameraProfile(width_px=640, height_px=480, fx_px=554.26, fy_px=554.26, cx_px=320.0, cy_px=240.0)


def test_that_calibrated_intrinsics_scale_to_a_size_of_their_aspect_ratio() -> None:
    camera = CameraModel.from_profile(CALIBRATED, 1280, 960)
    assert (camera.fx_px, camera.fy_px, camera.cx_px, camera.cy_px) == pytest.approx((1108.52, 1108.52, 640, 480))


@pytest.mark.parametrize(
    ("size", "said"), [((1280, 720), "x1.33 too tall for its width"), ((480, 480), "x1.33 too wide")]
)
def test_that_calibrated_intrinsics_are_refused_for_another_aspect_ratio_not_stretched_per_axis(
    size: tuple[int, int], said: str
) -> None:
    """Scaled per axis, a 4:3 calibration on 16:9 frames read y rays 4/3 too long: every path stretched, no word
    (R2's F8). Now refused, saying the sizes and how to fix it. Test fails before: fx 1108.52, fy 831.39."""
    with pytest.raises(UsageError, match=f"the camera delivers {size[0]}x{size[1]} images") as refused:
        CameraModel.from_profile(CALIBRATED, *size)
    assert "are for 640x480, another aspect ratio" in str(refused.value) and said in str(refused.value)
    assert f"calibrate at {size[0]}x{size[1]}" in str(refused.value.hint) and "horizontal_fov_deg" in str(
        refused.value.hint
    )


def test_that_the_field_of_view_form_takes_any_aspect_ratio() -> None:
    camera = CameraModel.from_profile(CameraProfile(), 1280, 720)
    assert camera.fx_px == pytest.approx(camera.fy_px) and (camera.cx_px, camera.cy_px) == (640, 360)
