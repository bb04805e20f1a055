import numpy as np
import pytest

from psom import PSOM
from psom.errors import NonFiniteError, ShapeError
from psom._meta import FactorizedMetaPSOM, MetaPSOM
from psom.tasks.visuomotor import MonocularSetup
from psom._tbox import FunctionTBox, PSOMTBox, TBox


@pytest.fixture(scope="module")
def mono():
    setup = MonocularSetup()
    cams = [setup.camera(r, a) for r, a in setup.prototype_positions().reshape(-1, 2)]
    tboxes = [PSOMTBox(setup.t_psom(c), ["u", "v"]) for c in cams]
    u_ref = np.array([c.project(setup.reference) for c in cams])
    return setup, cams, tboxes, u_ref, MetaPSOM.invest(u_ref, tboxes, shape=(3, 3))


def _pixel_to_table_error(model: PSOM, cam, X) -> float:
    q = np.column_stack([np.full((len(X), 2), np.nan), cam.project(X)])
    return float(np.linalg.norm(model.complete(q).x[:, :2] - X[:, :2], axis=1).mean())


def test_tboxes_satisfy_the_protocol():
    model = PSOM(np.arange(12.0).reshape(3, 2, 2))
    assert isinstance(PSOMTBox(model), TBox)
    assert isinstance(FunctionTBox(lambda x, w: x * w[0], [1.0]), TBox)


def test_psom_tbox_layout_is_component_major_and_parts_concatenate():
    W = np.random.default_rng(0).normal(size=(3, 2, 4))
    t = PSOMTBox(PSOM(W), [1, 3])
    assert np.array_equal(t.omega, np.concatenate([W[..., 1].ravel(), W[..., 3].ravel()]))
    assert np.array_equal(t.omega, np.concatenate([t.part([1]).omega, t.part([3]).omega]))
    new = np.arange(12.0)
    t.set_omega(new)
    assert np.array_equal(t.psom.weights[..., 1].ravel(), new[:6])
    assert np.array_equal(t.psom.weights[..., 0], W[..., 0])     # other components untouched
    assert np.array_equal(t.omega, new)


def test_meta_mapping_reproduces_every_prototype_at_its_context(mono):
    _, _, tboxes, u_ref, meta = mono
    assert meta.shape == (3, 3) and meta.n_context == 2 and meta.n_omega == 18
    omega, result = meta.predict(u_ref)
    assert result.all_converged
    expected = np.stack([t.omega for t in tboxes])
    assert np.allclose(omega, expected, rtol=0, atol=1e-7)
    # the reference vectors themselves are the prototypes, unchanged
    assert np.array_equal(meta.omegas.reshape(9, -1), expected)


def test_one_shot_adaptation_beats_the_nearest_prototype(mono):
    setup, _, tboxes, u_ref, meta = mono
    rng = np.random.default_rng(5)
    X = setup.random_points(50, rng)
    for r, a in [(900.0, 0.2), (1400.0, -0.1), (1150.0, 0.35)]:     # between the prototypes
        cam = setup.camera(r, a)
        c = cam.project(setup.reference)
        tbox = PSOMTBox(setup.t_psom(setup.camera(650.0, 0.0)), ["u", "v"])
        result = meta.adapt(tbox, c)
        assert result.converged
        nearest = tboxes[int(np.argmin(np.linalg.norm(u_ref - c, axis=1)))].psom
        adapted = _pixel_to_table_error(tbox.psom, cam, X)
        assert adapted < 0.5 * _pixel_to_table_error(nearest, cam, X)
        assert adapted < 15.0                                        # mm, on a 300 mm square
        # the adapted T-PSOM also maps the other way: table -> pixel
        q = np.column_stack([X[:, :2], np.full((50, 2), np.nan)])
        assert np.linalg.norm(tbox.psom.complete(q).x[:, 2:] - cam.project(X), axis=1).mean() < 6


def test_fine_tuning_after_one_shot_lowers_the_error(mono):
    setup, cams, *_, meta = mono
    rng = np.random.default_rng(7)
    X_test = setup.random_points(100, rng)
    cam = setup.camera(900.0, 0.2)                                  # between the prototypes
    tbox = PSOMTBox(setup.t_psom(cams[0]), ["u", "v"])
    meta.adapt(tbox, cam.project(setup.reference))
    one_shot = _pixel_to_table_error(tbox.psom, cam, X_test)
    positions = tbox.psom.weights[..., :2].copy()
    X = setup.random_points(50, rng)                    # the robot moves, the camera sees
    res = tbox.fine_tune(np.column_stack([X[:, :2], cam.project(X)]), rate=0.3)
    assert res.converged.all()
    tuned = _pixel_to_table_error(tbox.psom, cam, X_test)
    assert tuned < 0.5 * one_shot
    assert res.error[-10:].mean() < 0.5 * res.error[:10].mean()     # the on-line error falls too
    assert np.array_equal(tbox.psom.weights[..., :2], positions)    # only omega learns
    # observations located by the non-omega components: the same search as explicit weights
    again = PSOMTBox(setup.t_psom(cams[0]), ["u", "v"])
    meta.adapt(again, cam.project(setup.reference))
    p = np.r_[tbox.psom.metric_weights[:2], 0.0, 0.0]
    again.fine_tune(np.column_stack([X[:, :2], cam.project(X)]), p, rate=0.3)
    assert np.allclose(again.omega, tbox.omega)


def test_fine_tune_bad_input(mono):
    *_, tboxes, _, _ = mono
    with pytest.raises(ShapeError, match="rate"):
        tboxes[0].fine_tune(np.zeros((2, 4)), rate=np.ones(3))
    with pytest.raises(ValueError):
        tboxes[0].fine_tune(np.zeros((2, 4)), rate=1.5)
    with pytest.raises(ValueError):                              # no known non-omega component
        tboxes[0].fine_tune([np.nan, np.nan, 1.0, 2.0], rate=0.5)


def test_unavailable_context_sensors_are_completed_too(mono):
    # redundant context: the images of two reference points; either one alone suffices
    setup, cams, tboxes, _, _ = mono
    second = np.array([-100.0, 120.0, 60.0])
    ctx = np.array([np.concatenate([c.project(setup.reference), c.project(second)]) for c in cams])
    meta = MetaPSOM.invest(ctx, tboxes, shape=(3, 3))
    cam = setup.camera(1000.0, 0.15)
    c = np.concatenate([cam.project(setup.reference), cam.project(second)])
    full, _ = meta.predict(c)
    partial, result = meta.predict(np.where([1, 1, 0, 0], c, np.nan))
    assert result.converged
    assert np.array_equal(result.x[:2], c[:2])
    assert np.allclose(result.x[2:4], c[2:], atol=3.0)            # predicted sensor, pixels
    assert np.abs(partial - full).max() < 3.0


def test_function_tbox_adapts_in_place():
    c = np.linspace(0.0, 2.0, 5)[:, None]
    meta = MetaPSOM.invest(c, np.hstack([np.sin(c), np.cos(c)]))
    line = FunctionTBox(lambda x, w: w[0] * x + w[1], [0.0, 0.0])
    meta.adapt(line, [0.7])
    assert np.allclose(line.omega, [np.sin(0.7), np.cos(0.7)], atol=1e-3)
    assert np.allclose(line(np.array([1.0])), np.sin(0.7) + np.cos(0.7), atol=2e-3)


def _stereo_like():
    """Two monocular cameras on 3x3 grids each: omega splits into left and right parts."""
    setup = MonocularSetup()
    pos = setup.prototype_positions().reshape(-1, 2)
    left = [setup.camera(r, a) for r, a in pos]
    right = [setup.camera(r, a + np.pi / 2) for r, a in pos]
    ref = lambda cam: cam.project(setup.reference)                      # noqa: E731
    om = lambda cam: setup.t_psom(cam).weights[..., 2:].transpose(2, 0, 1).ravel()  # noqa: E731
    cL, cR = np.array([ref(c) for c in left]), np.array([ref(c) for c in right])
    oL, oR = np.array([om(c) for c in left]), np.array([om(c) for c in right])
    return setup, cL, cR, oL, oR


def test_factorized_and_joint_meta_psoms_agree_where_the_problem_factorizes():
    setup, cL, cR, oL, oR = _stereo_like()
    fact = FactorizedMetaPSOM([MetaPSOM.invest(cL, oL, shape=(3, 3)),
                               MetaPSOM.invest(cR, oR, shape=(3, 3))])
    # joint: a 3x3x3x3 lattice over (left position, right position)
    iL, iR = np.meshgrid(np.arange(9), np.arange(9), indexing="ij")
    iL = iL.reshape(3, 3, 3, 3)
    iR = iR.reshape(3, 3, 3, 3)
    joint = MetaPSOM.invest(np.concatenate([cL[iL], cR[iR]], -1),
                            np.concatenate([oL[iL], oR[iR]], -1))
    assert joint.shape == (3, 3, 3, 3) and joint.n_omega == fact.n_omega == 36
    rng = np.random.default_rng(2)
    for (rl, al), (rr, ar) in zip(setup.random_positions(3, rng), setup.random_positions(3, rng)):
        c_l = setup.camera(rl, al).project(setup.reference)
        c_r = setup.camera(rr, ar + np.pi / 2).project(setup.reference)
        f_omega, results = fact.predict([c_l, c_r], xtol=1e-9)
        j_omega, result = joint.predict(np.concatenate([c_l, c_r]), xtol=1e-9)
        assert result.converged and all(r.converged for r in results)
        assert np.allclose(f_omega, j_omega, atol=1e-6)


def test_factorized_adapt_installs_the_concatenation():
    setup, cL, cR, oL, oR = _stereo_like()
    fact = FactorizedMetaPSOM([MetaPSOM.invest(cL, oL, shape=(3, 3)),
                               MetaPSOM.invest(cR, oR, shape=(3, 3))])
    W = np.concatenate([setup.t_psom(setup.camera(1000, 0)).weights] * 2, axis=-1)
    tbox = PSOMTBox(PSOM(W), [2, 3, 6, 7])
    fact.adapt(tbox, [cL[4], cR[8]])
    assert np.allclose(tbox.part([2, 3]).omega, oL[4], atol=1e-7)
    assert np.allclose(tbox.part([6, 7]).omega, oR[8], atol=1e-7)


def test_state_round_trip(mono):
    *_, u_ref, meta = mono
    state, arrays = meta.to_state()
    import json
    json.dumps(state)
    again = MetaPSOM.from_state(state, arrays)
    assert again.n_context == meta.n_context and again.shape == meta.shape
    assert np.array_equal(again.predict(u_ref[2])[0], meta.predict(u_ref[2])[0])


def test_save_and_load(mono, tmp_path):
    import psom

    *_, u_ref, meta = mono
    again = psom.load(psom.save(meta, tmp_path / "meta.npz"))
    assert isinstance(again, MetaPSOM) and again.n_context == 2
    assert np.array_equal(again.psom.weights, meta.psom.weights)


def test_bad_input(mono):
    _, _, tboxes, u_ref, meta = mono
    with pytest.raises(ShapeError, match="8 T-Boxes for 9"):
        MetaPSOM.invest(u_ref, tboxes[:8], shape=(3, 3))
    with pytest.raises(ShapeError, match="holds 4 prototypes"):
        MetaPSOM.invest(u_ref, tboxes, shape=(2, 2))
    with pytest.raises(ShapeError, match="omega array"):
        MetaPSOM.invest(u_ref, np.zeros((8, 18)), shape=(3, 3))
    mixed = tboxes[:8] + [FunctionTBox(lambda x, w: x, np.zeros(3))]
    with pytest.raises(ShapeError, match="different sizes"):
        MetaPSOM.invest(u_ref, mixed, shape=(3, 3))
    with pytest.raises(ShapeError, match="18"):
        meta.adapt(FunctionTBox(lambda x, w: x, np.zeros(17)), u_ref[0])
    with pytest.raises(ShapeError):
        meta.adapt(tboxes[0], u_ref)                       # a batch is not one observation
    with pytest.raises(ShapeError):
        meta.predict(np.zeros(3))
    with pytest.raises(ShapeError):
        meta.predict(u_ref[0], metric=np.ones(5))
    with pytest.raises(ShapeError):
        MetaPSOM(meta.psom, 20)
    with pytest.raises(TypeError):
        MetaPSOM(np.zeros((3, 3)), 1)
    with pytest.raises(ShapeError):
        FactorizedMetaPSOM([meta, meta]).predict([u_ref[0]])
    with pytest.raises(ShapeError):
        FactorizedMetaPSOM([meta, meta]).adapt(tboxes[0], [u_ref[0], u_ref[1]])
    with pytest.raises(ShapeError):
        tboxes[0].set_omega(np.zeros(17))
    with pytest.raises(NonFiniteError):
        FunctionTBox(lambda x, w: x, [np.nan])
    with pytest.raises(ShapeError):
        PSOMTBox(meta.psom, [0, 0])
