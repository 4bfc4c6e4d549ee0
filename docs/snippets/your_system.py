"""Your own CasADi model under the event-triggered controller, end to end: the blocks of
docs/guide/your-system.md in order (the first tab of step 1). Run it from any folder; it
writes oscillator.png and oscillator_lssvr.png there."""

import casadi as ca
import numpy as np

import etmpc


def oscillator(k3: float, friction: float) -> etmpc.CasadiSystem:
    x, u = ca.SX.sym("x", 2), ca.SX.sym("u", 1)
    mass, k1, damping = 1.0, 2.0, 0.1
    spring = k1 * x[0] + k3 * x[0] ** 3
    xdot = ca.vertcat(x[1], (u[0] - spring - damping * x[1] - friction * ca.tanh(5 * x[1])) / mass)
    return etmpc.CasadiSystem.from_ode(x, u, xdot, dt=0.1, method="rk4", substeps=2)


model = oscillator(k3=1.0, friction=0.0)  # the nominal f
plant = oscillator(k3=2.0, friction=0.5)  # the real plant: stiffer spring, dry friction


Q, R, P = np.diag([10.0, 1.0]), np.array([[0.1]]), np.diag([20.0, 2.0])
X_BOX = ([-2.0, -4.0], [2.0, 4.0])  # where the closed loop is expected to stay
U_MAX = 5.0
mpc = etmpc.MPC(model, horizon=20, Q=Q, R=R, P=P, u_min=[-U_MAX], u_max=[U_MAX], x_min=X_BOX[0], x_max=X_BOX[1])
x0, ref = np.array([1.5, 0.0]), np.zeros(2)
sol = mpc.solve(x0, reference=ref)
print(sol.status.value, sol.iterations, f"{sol.solve_time * 1e3:.1f} ms, of which the model {sol.model_time * 1e3:.1f} ms")


rng = np.random.default_rng(0)
Z = rng.uniform([*X_BOX[0], -U_MAX], [*X_BOX[1], U_MAX], size=(300, 3))
D = np.array([plant.f(z[:2], z[2:]) - model.f(z[:2], z[2:]) for z in Z])
scale = [2.0, 4.0, U_MAX]  # fixed input scaling of z = (x, u): the box half-widths


def learner() -> etmpc.OnlineLSSVR:
    return etmpc.OnlineLSSVR(window=300, gamma=0.5, c=1e4, input_scale=scale)


g = learner()
g.extend(Z, D)


tuned = etmpc.OnlineLSSVR.tune(Z, D, gammas=[0.1, 0.3, 1, 3], cs=[1e2, 1e3, 1e4, 1e5], window=300, input_scale=scale)
loo = np.sqrt(np.mean(tuned.loo_residuals() ** 2))
print(f"β = {tuned.gamma}, c = {tuned.c:g}: leave-one-out RMS {loo:.4f} against RMS ‖d‖ {np.sqrt(np.mean(D ** 2)):.4f}")


consts = etmpc.Constants.compute(model, Q=Q, R=R, P=P, x_min=X_BOX[0], x_max=X_BOX[1],
                                 u_min=[-U_MAX], u_max=[U_MAX], reference=ref, horizon=20,
                                 compensator=g, lg="sampled", lg_samples=Z)
gamma = float(np.max(np.linalg.norm(D, axis=1)))  # the nominal model's disturbance bound γ
print(f"L_f = {consts.lf:.3f}, L_g = {consts.lg:.3f}, L_V = {consts.lv:.1f}, L_c = {consts.lc:.1f}, γ = {gamma:.3f}")


def controller(kind: str, kappa: float, safety: bool = True) -> etmpc.EventTriggeredMPC:
    scaled = consts.with_kappa(kappa)
    if kind == "periodic_mpc":
        return etmpc.EventTriggeredMPC(mpc, etmpc.PeriodicTrigger(), name=kind, safety_box=X_BOX)
    trigger = scaled.paper_trigger(sigma=0.5, bound=gamma)
    if kind == "standard_etmpc":
        return etmpc.EventTriggeredMPC(mpc, trigger, constants=scaled, name=kind, safety_box=X_BOX, safety=safety)
    return etmpc.EventTriggeredMPC(
        mpc, trigger, learner=learner(), pretrain=(Z, D), constants=scaled, name=kind, safety_box=X_BOX
    )


steps = 60
kappa = etmpc.calibrate_kappa(
    lambda k: controller("standard_etmpc", k, safety=False), plant, x0, steps, ref, target=0.25, iters=10
)
print(f"κ = {kappa:.3g}")


runs = {
    kind: etmpc.simulate(plant, controller(kind, kappa), x0, steps, ref)
    for kind in ("standard_etmpc", "lssvr_etmpc", "periodic_mpc")
}
for name, res in runs.items():
    s = res.summary()
    print(f"{name:<15} solves {s['triggers']:>2}  cost {s['closed_loop_cost']:8.3f} final error {s['final_error']:.4f}")
etmpc.plot.compare(runs, "oscillator.png", state_names=["p [m]", "v [m/s]"], input_names=["F [N]"])
runs["lssvr_etmpc"].plot("oscillator_lssvr.png", state_names=["p [m]", "v [m/s]"], input_names=["F [N]"])


ctrl = controller("lssvr_etmpc", kappa)
ctrl.reset(ref)
x = x0.copy()
for _ in range(steps):  # on the real plant: while running
    u = ctrl.step(x)  # x = measure(): learns, decides, solves when needed (warm-started)
    x = plant.f(x, u)  # apply(u), hold it for one sample, measure again
ctrl.observe(x)
print(ctrl.result().summary()["triggers"], "solves on the plant;", ctrl.last_decision)
