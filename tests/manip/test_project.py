"""`render.project`: world points land on the camera pixels that show them."""

import jax
import numpy as np

import envs.manip as manip
from envs.manip import render
from envs.manip.objects import OBJECTS


def test_object_centres_project_onto_their_colour():
    env = manip.make("Tabletop-O5", image_size=64)
    hits, total = 0, 0
    for seed in range(3):
        s = jax.jit(env.reset)(jax.random.PRNGKey(seed))
        rgb = np.asarray(jax.jit(env.render)(s)[0]).astype(float)
        obs = env.observe(s)
        pix = render.project(env.model, np.asarray(obs.object_pos[:10]))
        assert pix.shape == (10, 2)
        for i in np.flatnonzero(np.asarray(obs.present)):
            r, c = np.round((pix[i] + 1) / 2 * 63).astype(int)
            want = np.asarray(OBJECTS[i].rgba[:3]) * 255
            seen = rgb[r, c]
            # shading scales the colour by 0.55..1: compare directions, not magnitudes
            cos = seen @ want / (np.linalg.norm(seen) * np.linalg.norm(want) + 1e-9)
            hits += cos > 0.98
            total += 1
    assert hits == total, (hits, total)  # the camera does not draw the arm (scene.ROBOT_GROUP)


def test_projection_axes():
    env = manip.make("Tabletop-O5")
    cam = np.array([0.51, 0.0, 0.0])  # below the overhead camera (pos 0.51 0 1.05): the image centre
    np.testing.assert_allclose(render.project(env.model, cam), [0.0, 0.0], atol=1e-6)
    left, up = render.project(env.model, np.array([[0.51, 0.1, 0.0], [0.61, 0.0, 0.0]]))
    assert abs(left[0]) < 1e-6 and abs(up[1]) < 1e-6 and left[1] != 0 and up[0] != 0
