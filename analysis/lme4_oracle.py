"""lme4's ``glmer`` as the oracle of :mod:`analysis.glmm`: the same model fitted in R.

Not used by the report (which needs no R): the tests and ``benchmarks/glmm.py`` call it to
compare the estimates, standard errors and log-likelihood of the two. The data travel as a
CSV in a temporary directory, the results as tab-separated lines, through ``Rscript``
run as a subprocess. Debian's ``r-base-core`` and ``r-cran-lme4`` provide both.

``tight=True`` fits with bobyqa run to a final trust-region radius of 1e-10 (lme4's
default optimizer stops at a deviance change of about 1e-5, i.e. estimates good to ~1e-3 of
their standard error); the comparison is with the optimum, not with where an optimizer
stopped. ``tight=False`` is glmer's defaults, to say how far those are.
"""

from __future__ import annotations

import shutil
import subprocess
import tempfile
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

R_SCRIPT = r"""
suppressPackageStartupMessages(library(lme4))
args <- commandArgs(trailingOnly = TRUE)
d <- read.csv(args[1], stringsAsFactors = FALSE)
spec <- readLines(args[2])
formula <- as.formula(spec[1]); nAGQ <- as.integer(spec[2]); tight <- spec[3] == "tight"
d$participant <- factor(d$participant)
if ("condition" %in% names(d)) d$condition <- factor(d$condition, levels = strsplit(spec[4], ",")[[1]])
control <- if (tight) {
  glmerControl(optimizer = c("bobyqa", "bobyqa"), tolPwrss = 1e-13,
               optCtrl = list(rhobeg = 0.2, rhoend = 1e-10, maxfun = 1e5),
               check.conv.singular = "ignore", check.conv.grad = "ignore")
} else glmerControl(check.conv.singular = "ignore")
warnings <- character(0)
started <- proc.time()[["elapsed"]]
m <- withCallingHandlers(
  glmer(formula, data = d, family = binomial, nAGQ = nAGQ, control = control),
  warning = function(w) { warnings <<- c(warnings, conditionMessage(w));
                          invokeRestart("muffleWarning") })
elapsed <- proc.time()[["elapsed"]] - started
# The standard errors again from lme4's own deviance function, differentiated by Richardson
# extrapolation of central differences (vcov's deriv12 uses one step of 1e-4, whose
# rounding error reaches 1e-4 of a standard error when theta and beta are correlated).
devfun <- suppressWarnings(glmer(formula, data = d, family = binomial, nAGQ = nAGQ,
                                 control = control, devFunOnly = TRUE))
x <- c(getME(m, "theta"), fixef(m))
hess <- function(h) {
  k <- length(x); H <- matrix(0, k, k)
  for (i in 1:k) for (j in i:k) {
    ei <- replace(numeric(k), i, h); ej <- replace(numeric(k), j, h)
    H[i, j] <- H[j, i] <- (devfun(x + ei + ej) - devfun(x + ei - ej) -
                           devfun(x - ei + ej) + devfun(x - ei - ej)) / (4 * h * h)
  }
  H
}
H <- (4 * hess(1e-3) - hess(2e-3)) / 3
nt <- length(getME(m, "theta"))
se_exact <- sqrt(diag(2 * solve(H))[-seq_len(nt)])
line <- function(key, v) cat(key, paste(sprintf("%.17g", v), collapse = "\t"), sep = "\t", "\n")
line("fixef", fixef(m)); cat("names", paste(names(fixef(m)), collapse = "\t"), sep = "\t", "\n")
line("se", sqrt(diag(as.matrix(vcov(m)))))
line("se_rx", sqrt(diag(as.matrix(vcov(m, use.hessian = FALSE)))))
line("se_exact", se_exact)
line("loglik", as.numeric(logLik(m))); line("deviance", deviance(m))
line("theta", getME(m, "theta")); line("singular", as.integer(isSingular(m)))
line("seconds", elapsed)
cat("version", as.character(packageVersion("lme4")), sep = "\t", "\n")
cat("r_version", paste(R.version$major, R.version$minor, sep = "."), sep = "\t", "\n")
for (w in warnings) cat("warning", gsub("[\t\n]", " ", w), sep = "\t", "\n")
"""


@dataclass(frozen=True, kw_only=True)
class Lme4Fit:
    fixef: dict[str, float]
    se: dict[str, float]  # vcov(): deriv12's Hessian (lme4's default)
    se_rx: dict[str, float]  # vcov(use.hessian = FALSE): from the PIRLS factor RX
    se_exact: dict[str, float]  # lme4's deviance, Hessian by Richardson extrapolation
    loglik: float
    deviance: float
    theta: tuple[float, ...]
    singular: bool
    seconds: float  # glmer's own time (R's elapsed), without starting R
    warnings: tuple[str, ...]
    version: str
    r_version: str


def rscript() -> str | None:
    return shutil.which("Rscript")


def has_lme4() -> bool:
    """Whether Rscript runs and loads lme4."""
    path = rscript()
    if path is None:
        return False
    done = subprocess.run([path, "-e", "library(lme4); library(jsonlite)"],
                          capture_output=True, timeout=120)
    return done.returncode == 0


def glmer(frame: pd.DataFrame, formula: str, *, n_agq: int = 1, levels: list[str] | None = None,
          tight: bool = True, timeout: float = 600) -> Lme4Fit:
    """``glmer(formula, family = binomial, nAGQ = n_agq)`` on ``frame`` (one row per trial:
    ``participant``, ``yes`` (0/1) and the formula's other columns; ``condition`` becomes a
    factor with ``levels`` in that order, the first the reference)."""
    path = rscript()
    if path is None:
        raise FileNotFoundError("Rscript not found (apt-get install r-base-core r-cran-lme4)")
    levels = levels or sorted(frame["condition"].unique()) if "condition" in frame else []
    spec = "\n".join([formula, str(int(n_agq)), "tight" if tight else "default",
                      ",".join(levels)]) + "\n"
    with tempfile.TemporaryDirectory(prefix="psychoclick-lme4-") as tmp:
        data, spec_file, script = (Path(tmp) / f for f in ("data.csv", "spec.txt", "fit.R"))
        frame.to_csv(data, index=False)
        spec_file.write_text(spec)
        script.write_text(R_SCRIPT)
        done = subprocess.run([path, str(script), str(data), str(spec_file)],
                              capture_output=True, text=True, timeout=timeout)
    if done.returncode != 0:
        raise RuntimeError(f"glmer failed ({formula}):\n{done.stderr[-2000:]}")
    out: dict[str, list[str]] = {}
    warn = []
    for line in done.stdout.splitlines():
        key, *values = line.rstrip(" ").split("\t")
        values = [v.strip() for v in values if v.strip()]
        if key == "warning":
            warn.append(" ".join(values))
        else:
            out[key] = values
    names = out["names"]

    def named(key: str) -> dict[str, float]:
        return dict(zip(names, map(float, out[key]), strict=True))

    return Lme4Fit(
        fixef=named("fixef"), se=named("se"), se_rx=named("se_rx"), se_exact=named("se_exact"),
        loglik=float(out["loglik"][0]), deviance=float(out["deviance"][0]),
        theta=tuple(map(float, out["theta"])), singular=out["singular"][0] == "1",
        seconds=float(out["seconds"][0]), warnings=tuple(warn),
        version=out["version"][0], r_version=out["r_version"][0],
    )
