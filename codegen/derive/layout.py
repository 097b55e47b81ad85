"""The named blocks of a controller's vectors (the layout contract, docs/conventions.md):
x, theta, z, u, the measurements, and the rates of the controller's own states."""
from __future__ import annotations

from codegen.derive.program import Program
from codegen.derive.reference import ref_names
from codegen.derive.symbols import ref_name
from codegen.plant.friction import estimate_names, names as friction_names


class Blocks:
    """Blocks of x, theta, z, u, meas: (block, element names, symbols); the acceleration
    source (``self.source``) adds its own."""

    def plant_blocks(self):
        """Blocks of the true plant's parameters: values, and amplitude and frequency of variation."""
        m = self.m
        names = [s.name for s in self.varying]
        return [("plant", list(m.parameters), [self.plant[s] for s in m.param_symbols()]),
                ("vary_amp", names, self.var_amp), ("vary_omega", names, self.var_omega),
                ("vary_change", names, self.var_change), ("vary_at", names, self.var_at),
                ("vary_over", names, self.var_over)] + self._friction_blocks(self.fr_true, "friction")

    def _friction_blocks(self, syms, block):
        """The friction block (truth's or model's), or none where the plant has no friction."""
        return [(block, friction_names(self.fr), [s for row in syms for s in row])] if self.fr else []

    def theta_blocks(self, deployed=False):
        """Blocks of the flat parameter vector theta: (block, element names, symbols).

        ``deployed``: the deployed controller's, without the true plant's parameters."""
        m = self.m
        b = [("ctrl", [s.name for s in self.par.known], list(self.par.known))]
        b += self._friction_blocks(self.fr_model, "friction_model")
        b += self.adapter.model_blocks(self)
        if not deployed:
            b += self.plant_blocks()
        b.append(("Lambda", list(self.L), self.Lam))
        b.append(("kappa", list(m.coordinates), self.kap))
        b += self.adapter.gain_blocks(self)
        if self.fe:
            b.append(("Gamma_friction", estimate_names(self.fe), [g for row in self.Gam_fr for g in row]))
        b += self.source.theta_blocks(self)
        if self.v.table:                 # the desired path and derivatives 1 to 4 at t, given
            b.append(("ref", ref_names(self.L), [s for k in range(5) for s in self.des[k]]))
        else:
            b.append(("traj", list(m.traj_parameters), [m.syms[n] for n in m.traj_parameters]))
        b.append(("umax", list(m.inputs), self.umax))
        return b

    def x_blocks(self):
        """Blocks of the closed-loop state: positions, velocities, estimates, integrated references."""
        cs = self.m.coordinates
        b = [("q", list(cs), self.q), ("qd", [f"{c}_dot" for c in cs], self.qd)]
        b += self.adapter.x_blocks(self)
        b.append(("q_lr", [ref_name(c) for c in self.L], self.lr[0]))
        if self.integrate_mr:
            b.append(("q_mr", [ref_name(c) for c in self.M], self.mr[0]))
        if self.fe:                      # the friction estimates (their rates held over a sample)
            b.append(("fr_hat", [f"{n}_hat" for n in estimate_names(self.fe)], sum(self.frh, [])))
        return b

    def z_blocks(self):
        """Blocks of the memory z (the acceleration source's; empty for measured accelerations)."""
        return self.source.z_blocks(self)

    def u_blocks(self):
        return [("u", list(self.m.inputs), self.u)]

    def state_names(self):
        return [n for _, names, _ in self.x_blocks() for n in names]

    def state_symbols(self):
        return [s for _, _, syms in self.x_blocks() for s in syms]

    def memory_symbols(self):
        return [s for _, _, syms in self.z_blocks() for s in syms]

    def meas_blocks(self):
        """What the deployed controller reads beside q, qd (the source's measured inputs)."""
        return self.source.meas_blocks(self)

    def own_rate_blocks(self):
        """Rates of the controller's own states (p_hat, the law's filters, q_lr, q_mr) for the
        deployed controller's Euler step: x' blocks past q, qd."""
        b = list(self.adapter.rate_blocks(self, deployed=True))
        b.append(("q_lr_dot", [ref_name(c, 1) for c in self.L], self.lr[1]))
        if self.integrate_mr:
            b.append(("q_mr_dot", [ref_name(c, 1) for c in self.M], self.mr[1]))
        if self.fe:
            b.append(("fr_hat_dot", [f"{n}_hat_dot" for n in estimate_names(self.fe)], sum(self.frh_d, [])))
        return b

    def _common_inputs(self, prog: Program, deployed=False):
        prog.inputs["t"] = [self.t]
        prog.block_input("x", self.x_blocks())
        prog.block_input("theta", self.theta_blocks(deployed))
