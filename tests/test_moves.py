"""The vectorised differential-evolution moves (curling.samplers.moves), the step loop of the
emcee plugin and the sampler-space reparametrisation: against emcee itself (the same chain from
the same random state), the analytic moments of the proposals, and the stationary distribution
of known targets."""
import math
import warnings

import emcee
import numpy as np
import pytest
from toy_models import Gauss2D

from curling.parameters import Reparametrisation, default_reparam
from curling.results import ConvergenceWarning
from curling.samplers import moves as cm
from curling.samplers.emcee import EmceeSampler, _mt_seed


class BatchedGauss2D(Gauss2D):
    """Gauss2D evaluated for all the walkers of a move at once (the plugin's batched path)."""

    batched = True

    def log_prob_batch(self, t, log_likelihood=False):
        t = np.asarray(t, float)
        d = t - self.mean
        ll = self.lnorm - 0.5 * np.einsum("ij,jk,ik->i", d, self.icov, d)
        inside = np.all((t >= self.lo) & (t <= self.hi), axis=1)
        lp = np.where(inside, -2 * math.log(self.hi - self.lo) + ll, -np.inf)
        return lp, np.where(inside, ll, -np.inf)


def run(model, **kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        return EmceeSampler(progress=False, **kw).run(model)


def emcee_chain(model, p0, seed, nsteps, moves):
    """emcee's own EnsembleSampler from the plugin's initial positions and random state."""
    es = emcee.EnsembleSampler(len(p0), p0.shape[1], model.log_prob, moves=moves)
    st = emcee.State(p0, random_state=np.random.RandomState(_mt_seed(seed)).get_state())
    es.run_mcmc(st, nsteps)
    return es.get_chain()


@pytest.mark.parametrize("mix", ["stretch", "de", "mixed"])
def test_the_step_loop_and_de_move_give_emcees_chain(mix):
    """Our loop with emcee's moves, and our DEMove, reproduce emcee's chain bit for bit."""
    g = Gauss2D()
    p0 = np.random.default_rng(0).normal([1.0, -2.0], 0.5, size=(10, 2))
    ours, theirs = {"stretch": (None, None),
                    "de": ([(cm.DEMove(), 1.0)], [(emcee.moves.DEMove(), 1.0)]),
                    "mixed": ([(cm.DEMove(), 0.7), (emcee.moves.StretchMove(), 0.3)],
                              [(emcee.moves.DEMove(), 0.7), (emcee.moves.StretchMove(), 0.3)])
                    }[mix]
    res = run(g, nwalkers=10, nsteps=300, burn=0, seed=5, start=p0, moves=ours)
    ref = emcee_chain(g, p0, 5, 300, theirs)
    assert np.array_equal(res.chain, ref)
    assert 0.05 < res.acceptance_fraction.mean() < 0.9


def test_de_proposal_moments_on_a_gaussian_ensemble():
    """Jumps gamma (x_b - x_a) over distinct ordered pairs: mean 0 and covariance
    g0^2 (1 + sigma^2) 2 C with C the complement's sample covariance (ddof 1), since
    sum_{a != b} (x_b - x_a)(x_b - x_a)^T = 2 n (n - 1) C; and the same draws as emcee's."""
    rng = np.random.default_rng(1)
    cov = np.array([[1.0, 0.8, 0.0], [0.8, 2.0, -0.3], [0.0, -0.3, 0.5]])
    comp = rng.multivariate_normal(np.zeros(3), cov, size=40)
    s = np.tile([0.3, -0.2, 1.0], (200000, 1))
    mv = cm.DEMove(sigma=0.1)
    mv.setup(s)
    assert mv.g0 == pytest.approx(2.38 / math.sqrt(6))
    q, f = mv.get_proposal(s, [comp[:25], comp[25:]], np.random.RandomState(3))
    assert np.all(f == 0)
    d = q - s
    want = mv.g0 ** 2 * (1 + 0.1 ** 2) * 2 * np.cov(comp.T)
    se = np.sqrt(np.diag(want) / len(d))
    assert np.all(np.abs(d.mean(0)) < 4 * se)
    assert np.allclose(np.cov(d.T), want, rtol=0.02, atol=0.02 * np.max(want))
    em = emcee.moves.DEMove(sigma=0.1)
    em.setup(s)
    q1, _ = mv.get_proposal(s[:500], [comp[:25], comp[25:]], np.random.RandomState(3))
    q2, _ = em.get_proposal(s[:500], [comp[:25], comp[25:]], np.random.RandomState(3))
    assert np.array_equal(q1, q2)


def test_snooker_proposal_is_a_jump_along_the_line_through_z():
    """Each proposal lies on the line through x and one complementary walker z, displaced by
    gammas times the projection of (z1 - z2) on it, and carries the factor
    (ndim - 1) ln(|q - z| / |x - z|) of ter Braak & Vrugt (2008, Eq. 4)."""
    rng = np.random.default_rng(2)
    ndim = 4
    s = rng.normal(size=(300, ndim))
    c = [rng.normal(size=(5, ndim)) for _ in range(3)]
    pool = np.concatenate(c)
    q, f = cm.DESnookerMove(gammas=1.7).get_proposal(s, c, np.random.RandomState(4))
    for i in range(len(s)):
        ok = False
        for z in pool:
            e = (s[i] - z) / np.linalg.norm(s[i] - z)
            r = q[i] - s[i]
            if np.linalg.norm(r - (r @ e) * e) < 1e-9 * (1 + np.linalg.norm(r)):
                want = (ndim - 1) * math.log(np.linalg.norm(q[i] - z) / np.linalg.norm(s[i] - z))
                ok = ok or abs(f[i] - want) < 1e-9
        assert ok, i


@pytest.mark.parametrize("moves", ["de", "snooker", "de-small"])
def test_stationary_distribution_of_a_2d_gaussian(moves):
    """The chain's mean, widths and correlation are the target's (Gauss2D: means (1, -2),
    widths (1, 2), rho 0.6)."""
    g = BatchedGauss2D()
    mv = {"de": "de", "snooker": [(cm.DESnookerMove(), 1.0)],
          "de-small": [(cm.DEMove(gamma0=0.3), 0.5), (cm.DEMove(), 0.5)]}[moves]
    res = run(g, nwalkers=32, nsteps=3000, burn=300, seed=7, start=np.array([1.0, -2.0]),
              init_scale=0.5, moves=mv)
    se = g.sd / np.sqrt(res.ess)
    assert np.all(np.abs(res.mean() - g.mean) < 4 * se), (res.mean(), se)
    assert np.all(np.abs(res.std() / g.sd - 1) < 0.08), res.std()
    c = res.cov()
    assert abs(c[0, 1] / math.sqrt(c[0, 0] * c[1, 1]) - g.rho) < 0.06


class GammaTarget:
    """x ~ Gamma(k = 3) (mean 3, variance 3) and y ~ N(0, 1), on the prior box x in [0.05, 40],
    y in [-10, 10] (the box removes < 1e-4 of the mass)."""

    param_names = ("x", "y")
    ndim = 2
    lo = np.array([0.05, -10.0])
    hi = np.array([40.0, 10.0])

    def log_prior(self, t):
        t = np.asarray(t, float)
        return 0.0 if np.all((t >= self.lo) & (t <= self.hi)) else -math.inf

    def log_likelihood(self, t):
        return 2.0 * math.log(t[0]) - t[0] - 0.5 * t[1] ** 2

    def log_prob(self, t):
        lp = self.log_prior(t)
        return lp if lp == -math.inf else lp + self.log_likelihood(t)

    def prior_transform(self, u):
        return self.lo + (self.hi - self.lo) * np.asarray(u, float)

    batched = True

    def log_prob_batch(self, t, log_likelihood=False):
        t = np.asarray(t, float)
        inside = np.all((t >= self.lo) & (t <= self.hi), axis=1)
        x = np.where(inside, t[:, 0], 1.0)
        ll = np.where(inside, 2.0 * np.log(x) - x - 0.5 * t[:, 1] ** 2, -np.inf)
        return ll, ll


@pytest.mark.parametrize("kind", ["inverse", "log"])
def test_reparametrised_chain_samples_the_same_posterior(kind, tmp_path):
    """Sampling in 1/x or ln x with the Jacobian: the chain (in x) has Gamma(3)'s mean 3 and
    variance 3 (without the Jacobian it would follow p(x) |dy/dx|: x^0 e^-x, mean 1, for 1/x,
    x e^-x, mean 2, for ln x)."""
    m = GammaTarget()
    kw = dict(nwalkers=32, nsteps=3000, burn=300, seed=4, start=np.array([3.0, 0.0]),
              init_scale=0.3, moves="de", reparam={"x": kind})
    res = run(m, **kw)
    assert res.settings["reparam"] == {"x": kind}
    x = res.samples[:, 0]
    se = math.sqrt(3.0 / res.ess[0])
    assert abs(x.mean() - 3.0) < 4 * se, (x.mean(), se)
    assert abs(x.var() / 3.0 - 1) < 0.1
    assert np.all((x >= 0.05) & (x <= 40.0))
    # the stored log_prob is the model's, in the parameters
    for k in (0, 777, len(x) - 1):
        assert res.log_prob[k] == pytest.approx(m.log_prob(res.samples[k]), rel=1e-12)
    # interrupted and resumed: the same chain
    ck = str(tmp_path / "r.h5")
    kw["nsteps"] = 900
    res = run(m, **kw)

    def stop(it, state):
        if it == 600:       # the callback sees the parameters (the chain's rows), not 1/x
            assert np.array_equal(state.coords, res.chain[it - 1 - kw["burn"]])
        if it == 700:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run(m, **kw, checkpoint=ck, callback=stop)
    again = run(m, **kw, checkpoint=ck)
    assert np.array_equal(again.chain, res.chain)
    with pytest.raises(ValueError, match="other settings"):
        run(m, **{**kw, "reparam": None}, checkpoint=ck)


def test_reparametrisation_maps_and_jacobian():
    r = Reparametrisation(("a", "b", "c"), {"a": "inverse", "c": "log"}, lower=[1.0, -5.0, 0.1])
    x = np.array([[2.0, -1.0, 0.5], [900.0, 3.0, 7.0]])
    y = r.to_sampler(x)
    assert np.allclose(y, [[0.5, -1.0, math.log(0.5)], [1 / 900.0, 3.0, math.log(7.0)]])
    assert np.allclose(r.to_params(y), x, rtol=1e-15)
    # ln|dx/dy| from central differences of to_params
    h = 1e-6
    for row in y:
        jac = np.empty((3, 3))
        for j in range(3):
            dy = np.zeros(3)
            dy[j] = h * max(abs(row[j]), 1e-3)
            jac[:, j] = (r.to_params(row + dy) - r.to_params(row - dy)) / (2 * dy[j])
        assert r.log_jacobian(row) == pytest.approx(math.log(abs(np.linalg.det(jac))), abs=1e-6)
    assert r.log_jacobian(np.array([-0.1, 0.0, 0.0])) == -math.inf
    assert r.outside(np.array([[0.0, 0.0, 0.0], [0.1, 0.0, 0.0]])).tolist() == [True, False]
    assert default_reparam(["halo1.x", "halo1.r_cut", "bcg.r_cut", "halo1.r_core"]) == \
        {"halo1.r_cut": "inverse", "bcg.r_cut": "inverse"}



def test_cartesian_ellipticity_maps_and_jacobian():
    """(e, theta) <-> (e cos 2 theta, e sin 2 theta) with the angle's branch centred on its
    prior, and ln|dx/dy| against central differences of to_params."""
    names = ("a", "h.e", "h.theta", "c")
    r = Reparametrisation(names, {"a": "inverse", "h.e": "cartesian", "c": "log"},
                          lower=[1.0, 0.0, 100.0, 0.1], upper=[9.0, 0.95, 190.0, 5.0])
    x = np.array([[2.0, 0.3, 110.0, 0.5], [5.0, 0.9, 181.0, 2.0], [3.0, 0.01, 145.0, 1.0]])
    y = r.to_sampler(x)
    phi = np.radians(2 * x[:, 2])
    assert np.allclose(y[:, 1], x[:, 1] * np.cos(phi)) and np.allclose(y[:, 2], x[:, 1] * np.sin(phi))
    assert np.allclose(r.to_params(y), x, rtol=1e-12, atol=1e-12)
    # every angle of the pair maps into the branch (145 - 90, 145 + 90] deg
    ang = np.linspace(-np.pi, np.pi, 37)
    th = r.to_params(np.column_stack([np.full(37, 2.0), np.cos(ang), np.sin(ang),
                                      np.zeros(37)]))[:, 2]
    assert np.all((th > 55.0 - 1e-9) & (th <= 235.0 + 1e-9))
    assert np.allclose(np.cos(np.radians(2 * th)), np.cos(ang)) and \
        np.allclose(np.sin(np.radians(2 * th)), np.sin(ang))
    h = 1e-6
    for row in y:
        jac = np.empty((4, 4))
        for j in range(4):
            dy = np.zeros(4)
            dy[j] = h * max(abs(row[j]), 1e-3)
            jac[:, j] = (r.to_params(row + dy) - r.to_params(row - dy)) / (2 * dy[j])
        assert r.log_jacobian(row) == pytest.approx(math.log(abs(np.linalg.det(jac))), abs=1e-5)
    assert r.log_jacobian(np.array([0.5, 0.0, 0.0, 0.0])) == -math.inf      # e = 0: no angle
    assert default_reparam(["h.x", "h.e", "h.theta", "g.e", "s.gamma", "s.theta"],
                           ellipticity=True) == {"h.e": "cartesian"}
    assert default_reparam(["h.e", "h.theta"]) == {}
    with pytest.raises(ValueError, match="at most 180 deg"):
        Reparametrisation(("h.e", "h.theta"), {"h.e": "cartesian"}, lower=[0, -100],
                          upper=[0.9, 100])
    with pytest.raises(ValueError, match="angle 'h.theta', which is not free"):
        Reparametrisation(("h.e",), {"h.e": "cartesian"})
    with pytest.raises(ValueError, match="ellipticity '<component>.e'"):
        Reparametrisation(("h.x", "h.theta"), {"h.x": "cartesian"})
    with pytest.raises(ValueError, match="cannot have a transform of its own"):
        Reparametrisation(("h.e", "h.theta"), {"h.e": "cartesian", "h.theta": "log"})


class FlatEllipticity(BatchedGauss2D):
    """A posterior flat in (e, theta) on [0, 0.9] x [-30, 60] deg: its marginals are uniform,
    e of mean 0.45 and variance 0.9^2 / 12, theta of mean 15 deg and variance 90^2 / 12.
    Sampled in (e1, e2) without the Jacobian 1 / e, e would follow p(e) = 2 e / 0.81 (mean 0.6)."""

    param_names = ("h.e", "h.theta")

    def __init__(self):
        super().__init__()
        self.lo, self.hi = np.array([0.0, -30.0]), np.array([0.9, 60.0])

    def log_prior(self, t):
        t = np.asarray(t, float)
        return 0.0 if np.all((t >= self.lo) & (t <= self.hi)) else -math.inf

    def log_likelihood(self, t):
        return 0.0

    def log_prob(self, t):
        return self.log_prior(t)

    def prior_transform(self, u):
        return self.lo + (self.hi - self.lo) * np.asarray(u, float)

    def log_prob_batch(self, t, log_likelihood=False):
        t = np.asarray(t, float)
        inside = np.all((t >= self.lo) & (t <= self.hi), axis=1)
        lp = np.where(inside, 0.0, -np.inf)
        return lp, lp


def test_cartesian_ellipticity_chain_samples_the_posterior(tmp_path):
    m = FlatEllipticity()
    kw = dict(nwalkers=32, nsteps=4000, burn=400, seed=3, start=np.array([0.45, 15.0]),
              init_scale=0.3, moves="de", reparam={"h.e": "cartesian"})
    assert run(m, **{**kw, "nsteps": 20, "burn": 5, "reparam": "auto"}).settings["reparam"] is None
    res = run(m, **kw)
    assert res.settings["reparam"] == {"h.e": "cartesian"}
    for j, (mean, var) in enumerate([(0.45, 0.81 / 12), (15.0, 8100.0 / 12)]):
        x = res.samples[:, j]
        se = math.sqrt(var / res.ess[j])
        assert abs(x.mean() - mean) < 4 * se, (j, x.mean(), se)
        assert abs(x.var() / var - 1) < 0.1, (j, x.var(), var)
    assert np.all((res.samples >= m.lo) & (res.samples <= m.hi))
    # interrupted and resumed: the same chain; a checkpoint of another space is refused
    ck = str(tmp_path / "e.h5")
    kw["nsteps"] = 900
    res = run(m, **kw)

    def stop(it, state):
        if it == 500:
            raise KeyboardInterrupt
    with pytest.raises(KeyboardInterrupt):
        run(m, **kw, checkpoint=ck, callback=stop)
    assert np.array_equal(run(m, **kw, checkpoint=ck).chain, res.chain)
    with pytest.raises(ValueError, match="other settings.*reparam: checkpoint "
                                         "\\{'h.e': 'cartesian'\\}, now None"):
        run(m, **{**kw, "reparam": None}, checkpoint=ck)

class CutGauss(BatchedGauss2D):
    param_names = ("h.r_cut", "b")


def test_auto_reparam_transforms_the_positive_truncation_radii():
    pos = run(CutGauss(mean=(3.0, 3.0), lo=0.5, hi=10.0), nwalkers=8, nsteps=20, seed=1,
              start=np.array([3.0, 3.0]), reparam="auto")
    assert pos.settings["reparam"] == {"h.r_cut": "inverse"}
    neg = run(CutGauss(), nwalkers=8, nsteps=20, seed=1, start=np.array([1.0, -2.0]),
              reparam="auto")           # a prior reaching below 0: sampled as it is
    assert neg.settings["reparam"] is None


def test_reparametrisation_errors():
    with pytest.raises(ValueError, match="positive lower prior bound.*'a': -1.0"):
        Reparametrisation(("a",), {"a": "log"}, lower=[-1.0])
    with pytest.raises(ValueError, match="unknown transforms.*sqrt"):
        Reparametrisation(("a",), {"a": "sqrt"})
    with pytest.raises(ValueError, match="no free parameters \\['z'\\]"):
        Reparametrisation(("a",), {"z": "log"})
    with pytest.raises(TypeError, match="reparam must be None, 'auto' or a dict"):
        EmceeSampler(reparam="log")
    with pytest.raises(ValueError, match="reparam=.*positive lower prior bound"):
        EmceeSampler(nwalkers=8, nsteps=10, reparam={"a": "inverse"}, progress=False,
                     start=np.array([1.0, -2.0])).run(Gauss2D())
    with pytest.raises(ValueError, match="gamma0 must be a finite number > 0"):
        cm.DEMove(gamma0=0.0)
    with pytest.raises(ValueError, match="gammas must be a finite number > 0"):
        cm.DESnookerMove(gammas=float("nan"))
