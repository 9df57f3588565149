"""A block-structured NLP whose derivatives are assembled from small SX blocks.

A shooting transcription is a sum of identical pieces: each interval's
constraints depend on a handful of decision variables (its two nodes, its
control, the epigraph variable). CasADi's own derivatives of the whole NLP are
either slow to build (an SX graph of every interval, about 1 s for N = 100)
or slow to evaluate (an MX graph, about 9 ms an Ipopt iteration). Here each
kind of block is differentiated once, as a small SX function of its own
variables; its Jacobian and Lagrangian Hessian are mapped over the instances
and scattered into the global sparse matrices by constant index maps. Building
costs milliseconds and an evaluation costs what the SX graph costs.

Contract: a ``Block`` is an SX function ``phi(v, p) -> g`` of its ``nv`` local
variables and the NLP parameters, with ``var_index`` (nv x instances) the
global indices of each instance's variables, listed in increasing order (so
that the upper triangle of a local Hessian is the upper triangle of the
global one). The constraints of the NLP are the blocks' outputs in order,
instance by instance. In a multi-scenario NLP the parameters are a matrix
(``p_rows`` x scenarios, stored column by column) and ``p_cols`` says which
column each instance reads.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from .. import interrupts
from .compiled import compiled_all


@dataclass
class Block:
    phi: ca.Function          # (v[nv], p) -> g[ng]
    var_index: np.ndarray     # nv x n global indices of each instance's variables
    p_cols: np.ndarray | None = None  # per instance, its column of the parameter matrix (None: all of p)

    @property
    def n(self) -> int:
        return self.var_index.shape[1]

    @property
    def ng(self) -> int:
        return self.phi.size1_out(0)


def _local_derivatives(phi: ca.Function):
    """(phi, its Jacobian, the upper triangle of its Lagrangian Hessian) as SX functions."""
    v = ca.SX.sym("v", phi.size1_in(0))
    p = ca.SX.sym("p", phi.size1_in(1))
    lam = ca.SX.sym("lam", phi.size1_out(0))
    g = phi(v, p)
    jac = ca.Function("jac_" + phi.name(), [v, p], [ca.jacobian(g, v)])
    hess = ca.Function("hess_" + phi.name(), [v, p, lam], [ca.triu(ca.hessian(ca.dot(lam, g), v)[0])])
    return phi, jac, hess


def scatter(rows, cols, shape):
    """Sparsity of the (row, col) entries and a sparse 0/1 matrix summing entries onto its nonzeros."""
    rows, cols = np.asarray(rows, dtype=np.int64), np.asarray(cols, dtype=np.int64)
    lin = cols * shape[0] + rows
    uniq, pos = np.unique(lin, return_inverse=True)  # column-major order: CasADi's nonzero order
    sp = ca.Sparsity.triplet(shape[0], shape[1], (uniq % shape[0]).tolist(), (uniq // shape[0]).tolist())
    A = ca.DM(ca.Sparsity.triplet(uniq.size, lin.size, pos.tolist(), list(range(lin.size))), 1.0)
    return sp, A


def structured_nlp(nw: int, p: ca.MX, blocks: list[Block], f_fun: ca.Function, name: str = "nlp",
                   compile_blocks: bool | None = False, p_rows: int | None = None):
    """NLP dict and the ``jac_g``/``hess_lag`` functions for ``nlpsol`` options.

    ``f_fun(w, p) -> f`` is the (cheap, SX) objective on the whole decision vector;
    ``compile_blocks``: the blocks and their derivatives as compiled C, built now where the disk cache lacks them;
    False: compiled C where the cache holds them and the virtual machine where not, queued for ``softstart
    compile`` (``compiled.compiled_all``); None: the virtual machine, the cache neither read nor written (blocks
    that no other NLP shares, whose hashing alone costs more than they run). The same numbers every way;
    ``p_rows``: rows of the parameter matrix that blocks with ``p_cols`` read.
    """
    P_mat = ca.reshape(p, p_rows, p.numel() // p_rows) if p_rows else None
    w = ca.MX.sym("w", nw)
    lam_f = ca.MX.sym("lam_f")
    ng = sum(b.n * b.ng for b in blocks)
    lam_g = ca.MX.sym("lam_g", ng)
    g_parts, g_fast, j_vals, j_rows, j_cols, h_vals, h_rows, h_cols = [], [], [], [], [], [], [], []
    row0 = 0
    local = []
    for b in blocks:
        interrupts.check()  # building derivatives hashes SX a million times, and SX.__hash__ has a bare except
        local += _local_derivatives(b.phi)
    fast = local if compile_blocks is None else compiled_all(local, now=compile_blocks)
    for i, b in enumerate(blocks):
        phi, jac, hess = fast[3 * i:3 * i + 3]
        idx = b.var_index
        V = ca.reshape(w[idx.ravel(order="F").tolist()], idx.shape[0], b.n)
        pb = p if b.p_cols is None else P_mat[:, [int(c) for c in b.p_cols]]
        g_parts.append(ca.vec(b.phi.map(b.n)(V, pb)))  # differentiable, for CasADi's own use
        g_fast.append(ca.vec(phi.map(b.n)(V, pb)))
        L = ca.reshape(lam_g[row0:row0 + b.n * b.ng], b.ng, b.n)
        j_sp, h_sp = jac.sparsity_out(0), hess.sparsity_out(0)
        jr, jc = j_sp.get_triplet()
        hr, hc = h_sp.get_triplet()
        j_vals.append(ca.vec(jac.map(b.n)(V, pb).nz[:]))
        h_vals.append(ca.vec(hess.map(b.n)(V, pb, L).nz[:]))
        inst = np.arange(b.n)
        j_rows.append((row0 + inst[:, None] * b.ng + np.asarray(jr)[None, :]).ravel())
        j_cols.append(idx[np.asarray(jc, dtype=int)[None, :].repeat(b.n, 0), inst[:, None]].ravel())
        h_rows.append(idx[np.asarray(hr, dtype=int)[None, :].repeat(b.n, 0), inst[:, None]].ravel())
        h_cols.append(idx[np.asarray(hc, dtype=int)[None, :].repeat(b.n, 0), inst[:, None]].ravel())
        row0 += b.n * b.ng
    # the objective's Hessian: CasADi's own on the small SX objective
    ws, ps = ca.SX.sym("w", nw), ca.SX.sym("p", p.numel())
    Hf = ca.triu(ca.hessian(f_fun(ws, ps), ws)[0])
    hf_fun = ca.Function("hess_f", [ws, ps], [Hf])
    fr, fc = Hf.sparsity().get_triplet()
    h_vals.append(lam_f * ca.vec(hf_fun(w, p).nz[:]))
    h_rows.append(np.asarray(fr, dtype=int))
    h_cols.append(np.asarray(fc, dtype=int))
    g = ca.vertcat(*g_parts)
    j_sp, J_sum = scatter(np.concatenate(j_rows), np.concatenate(j_cols), (ng, nw))
    h_sp, H_sum = scatter(np.concatenate(h_rows), np.concatenate(h_cols), (nw, nw))
    J = ca.MX(j_sp, ca.mtimes(J_sum, ca.vertcat(*j_vals)))
    H = ca.MX(h_sp, ca.mtimes(H_sum, ca.vertcat(*h_vals)))
    f = f_fun(w, p)
    jac_g = ca.Function(f"{name}_jac_g", [w, p], [ca.vertcat(*g_fast), J], ["x", "p"], ["g", "jac_g_x"])
    hess_lag = ca.Function(f"{name}_hess_l", [w, p, lam_f, lam_g], [H],
                           ["x", "p", "lam_f", "lam_g"], ["triu_hess_gamma_x_x"])
    return {"x": w, "p": p, "f": f, "g": g}, {"jac_g": jac_g, "hess_lag": hess_lag}
