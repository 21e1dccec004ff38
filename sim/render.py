"""Off-screen views of a scene from its metrology camera, one `mujoco.Renderer` reused.

A camera with lens distortion is rendered as its ideal, wider and supersampled view and
resampled through OpenCV's distortion model (`sim.lens`); one without is rendered directly at
its own size.

A fixed camera (eye-to-hand) sees the same sky behind every view, and the sky's full-screen
cube-map lookups are half of what Mesa's CPU renderer spends on a view (20 of 40 ms at
1280x960). Without MSAA a pixel shows either the nearest geometry or the sky, never a blend,
so the sky is rendered once (every geom hidden) and each view without it: the pixels no
geometry covered (depth still at the far plane) are filled from the sky image. The views are
those of `mujoco.Renderer.render` bit for bit (tests/sim/test_sim_render.py).
"""

from __future__ import annotations

import cv2
import numpy as np

from . import _mujoco as mj
from .glare import GlareSpot, glare_geom_ids, place_glare
from .lens import lens_resampler
from .noise import NoiseSpec, corrupt_image, light_scales
from .scene import Scene, set_joints


class BoardRenderer:
    """Renders the scene's camera view at given joint angles.

    Parameters
    ----------
    scene : Scene
    grayscale : bool
        uint8 images of shape (H, W) when True, (H, W, 3) RGB otherwise.

    Use as a context manager (or call `close`) to free the GL context.
    """

    def __init__(self, scene: Scene, grayscale: bool = True) -> None:
        self.scene = scene
        self.grayscale = grayscale
        self.data = mj.mujoco.MjData(scene.model)
        cam = scene.render_camera or scene.camera
        self._lens = lens_resampler(scene.camera, scene.render.supersample) \
            if scene.camera.distorted else None
        if self._lens is not None and (self._lens.render_camera.width, self._lens.render_camera
                                       .height) != (cam.width, cam.height):
            raise ValueError("the scene's render camera is not its lens's (build_scene with "
                             "the same RenderSpec)")
        if not scene.model.light_castshadow.any():
            # MuJoCo allocates the shadow map (4096^2 floats, 64 MB a renderer) even when no
            # light casts a shadow; without one the pixels are the same
            scene.model.vis.quality.shadowsize = 0
        self._renderer = mj.mujoco.Renderer(scene.model, height=cam.height, width=cam.width)
        model = scene.model
        self._sky: np.ndarray | None = None  # the fixed camera's sky, (H, W, 3) bottom-up
        self._fixed_sky = (scene.setup != "eye_in_hand" and scene.render.msaa_samples == 0
                           and bool((model.tex_type == mj.mujoco.mjtTexture.mjTEXTURE_SKYBOX)
                                    .any()) and hasattr(self._renderer, "_mjr_context"))
        self._light_diffuse = model.light_diffuse.copy()
        self._headlight = (model.vis.headlight.ambient.copy(), model.vis.headlight.diffuse.copy())
        self._glare_ids = glare_geom_ids(model)

    def _set_light(self, scale: float) -> None:
        model = self.scene.model
        model.light_diffuse[:] = self._light_diffuse * scale
        model.vis.headlight.ambient[:] = self._headlight[0] * scale
        model.vis.headlight.diffuse[:] = self._headlight[1] * scale

    def render(self, q_rad: np.ndarray, light_scale: float = 1.0,
               glare: GlareSpot | None = None) -> np.ndarray:
        """One noise-free view.

        Parameters
        ----------
        q_rad : array, shape (7,)
            Joint angles of the arm.
        light_scale : float
            Relative intensity of every light (times the scene's ``render.light_scale``).
        glare : GlareSpot, optional
            The view's highlight (`sim.glare`; a scene built with ``glare_share > 0``).

        Returns
        -------
        image : array of uint8, shape (H, W) or (H, W, 3)
        """
        if self._glare_ids is not None:
            place_glare(self.scene.model, self._glare_ids, glare)
        elif glare is not None:
            raise ValueError("a glare spot needs a scene built with render glare_share > 0")
        set_joints(self.scene, self.data, q_rad)
        self._set_light(light_scale * self.scene.render.light_scale)
        try:
            self._renderer.update_scene(self.data, camera=self.scene.camera_id)
            rgb = self._render_rgb() if self._fixed_sky else self._renderer.render()
        finally:
            self._set_light(1.0)
        if self._lens is None:
            return cv2.cvtColor(rgb, cv2.COLOR_RGB2GRAY) if self.grayscale else rgb.copy()
        # the grey conversion's weights are linear, so grey first then resample is exact
        ideal = cv2.cvtColor(rgb.astype(np.float32), cv2.COLOR_RGB2GRAY) if self.grayscale \
            else rgb
        return self._lens.apply(ideal)

    def _render_rgb(self) -> np.ndarray:
        """The updated scene's view, (H, W, 3) uint8, drawn over the once-rendered sky
        (module docstring): what `mujoco.Renderer.render` returns."""
        r, mujoco = self._renderer, mj.mujoco
        # mujoco.Renderer has no call that reads colour and depth of one render; its context
        # does (mujoco 4.0.1, requirements.lock)
        ctx, rect = r._mjr_context, r._rect
        r._gl_context.make_current()
        rgb = np.empty((r.height, r.width, 3), np.uint8)
        if self._sky is None:  # once: every geom and site hidden, the sky alone
            hidden = mujoco.MjvOption()
            hidden.geomgroup[:] = 0
            hidden.sitegroup[:] = 0
            r.update_scene(self.data, camera=self.scene.camera_id, scene_option=hidden)
            if r.scene.ngeom:  # something the options do not hide: render as usual
                self._fixed_sky = False
                r.update_scene(self.data, camera=self.scene.camera_id)
                return r.render()
            mujoco.mjr_render(rect, r.scene, ctx)
            mujoco.mjr_readPixels(rgb, None, rect, ctx)
            self._sky = rgb.copy()
            r.update_scene(self.data, camera=self.scene.camera_id)
        skybox = mujoco.mjtRndFlag.mjRND_SKYBOX
        depth = np.empty((r.height, r.width), np.float32)
        r.scene.flags[skybox] = False
        try:
            mujoco.mjr_render(rect, r.scene, ctx)
        finally:
            r.scene.flags[skybox] = True
        mujoco.mjr_readPixels(rgb, depth, rect, ctx)
        # nothing drawn: the depth is still the far plane's, 0 (the renderer's mjDEPTH_ZEROFAR);
        # OpenCV's masked copy takes 0.5 ms, numpy's 10 ms
        rgb = cv2.copyTo(self._sky, cv2.compare(depth, 0.0, cv2.CMP_EQ), rgb)
        return np.ascontiguousarray(rgb[::-1])  # GL's rows run bottom-up

    def render_batch(self, q_rad: np.ndarray, noise: NoiseSpec | None = None,
                     rng: np.random.Generator | None = None, progress: bool = False
                     ) -> list[np.ndarray]:
        """Views at many joint configurations, with light jitter and image noise.

        Parameters
        ----------
        q_rad : array, shape (n_views, 7)
            Actual joint angles (see `sim.noise.actual_joints`).
        noise : NoiseSpec, optional
            None for noise-free images.
        rng : numpy.random.Generator, optional
            Required when ``noise`` asks for light jitter or image noise.
        progress : bool
            Show a tqdm progress bar.

        Returns
        -------
        images : list of uint8 arrays, one per view
        """
        q = np.atleast_2d(np.asarray(q_rad, dtype=float))
        noise = noise or NoiseSpec.none()
        if rng is None:
            if noise != NoiseSpec(joint_sigma_rad=noise.joint_sigma_rad):
                raise ValueError("render_batch needs an rng for image noise or light jitter")
            rng = np.random.default_rng(0)  # never drawn from
        scales = light_scales(len(q), noise, rng)
        rows = q
        if progress:
            from tqdm import tqdm
            rows = tqdm(q, desc="render", unit="view")
        return [corrupt_image(self.render(qi, s), noise, rng) for qi, s in zip(rows, scales)]

    def close(self) -> None:
        """Free the renderer's GL context."""
        self._renderer.close()

    def __enter__(self) -> BoardRenderer:
        return self

    def __exit__(self, *exc) -> None:
        self.close()
