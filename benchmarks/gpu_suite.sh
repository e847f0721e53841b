#!/usr/bin/env bash
# The GPU benchmark suite, in parts that each fit one call of the device machine (under
# 10 minutes): bash benchmarks/gpu_suite.sh OUT_DIR a, then ... b, then ... c. Part a: swarm
# throughput, the NG-PSO generation and the scaling sweeps; part b: natural gradients, time to
# target and MJX throughput; part c: the fitness's compile time, MJX solver settings and
# the walker's goals, and the multi-device scaling run (all the host's GPUs; on a multi-GPU
# kind run it alone, with --mode distributed as a second call). Part d: the biped's
# push training and pushes on MJX; part e: the control suite's walker on MJX; part w:
# MJX's JAX against its Warp implementation, for the biped and the walker. Each step is
# time-boxed, so that one slow step cannot take the others' results with it; the JSON
# lands in OUT_DIR (commit it to benchmarks/results/). At most eight files come back
# from one call, gpu.txt and suite.log included: a part writes no more than six JSON
# files. MuJoCo needs no GL.
set -u
out=${1:?usage: gpu_suite.sh OUT_DIR a|b|c|d|e|w}
part=${2:?usage: gpu_suite.sh OUT_DIR a|b|c|d|e|w}
mkdir -p "$out"
export MUJOCO_GL=disable
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader | tee "$out/gpu.txt"
step() {  # step SECONDS NAME ARGS...: run one benchmark into OUT_DIR/NAME, never stop
  local limit=$1 name=$2
  shift 2
  echo "== $name" | tee -a "$out/suite.log"
  timeout "$limit" python3 "$@" --out "$out/$name" >>"$out/suite.log" 2>&1 \
    || echo "$name: exit $?" | tee -a "$out/suite.log"
}
if [ "$part" = a ]; then
  # Time boxes from the first H200 run (2026-12-14): bench_simulate took over 150 s for
  # three sizes, the swarm fitness of training compiles in about 30 s a size on the GPU,
  # and the exact estimator over all steps does not fit at 262144 (69 GB of Jacobians).
  # The scaling sweep saves after every size, so a cut keeps what it measured.
  step 200 simulate benchmarks/bench_simulate.py --sizes 65536 262144
  step 180 generation benchmarks/bench_generation.py --sizes 4096 262144 --samples 16 32 \
    --skip exact --fused
  step 180 scaling benchmarks/bench_scaling.py --particles 64 1024 16384 262144 1048576 \
    --run-max 1048576 --fixed 65536 --steps 250 1000 4000 --neurons 1 3 8 --ng-size 4096
elif [ "$part" = b ]; then
  # Time to target comes first: the README's GPU time to target waits on it.
  step 150 time_to_target benchmarks/bench_time_to_target.py --sizes 4096 65536 \
    --skip numpy_algorithm1 pyswarms_gbest
  step 90 ng_kernel benchmarks/bench_ng_kernel.py --sizes 4096 65536 --cycles 2 10
  step 150 natural_gradient benchmarks/bench_natural_gradient.py \
    --sizes 1 256 1024 4096 16384 65536 --batch-size 1024 \
    --max-size exact_dense=65536 enac_M64=16384 enac_M630=4096
  step 60 generation_T200 benchmarks/bench_generation.py --cycles 2 \
    --sizes 4096 65536 --samples 32 --skip exact --peers
  step 120 mjx benchmarks/bench_mjx.py --sizes 16384 65536
elif [ "$part" = d ]; then
  # The biped's pushes: MJX throughput at 65536 worlds, push training on MJX (a swarm of
  # 64 controllers, each scored over 32 walks of 20 s, 31 of them pushed) and the pushed
  # walks of the trained controller: uniform pushes of up to 5 and 10 N, and fixed ones
  # of 2 to 30 N for the largest that 90% survive.
  step 120 mjx benchmarks/bench_mjx.py --sizes 16384 65536 --impl jax
  step 220 push_train benchmarks/train_walker.py --backend mjx --particles 64 \
    --pushes 31 --push-force 12 --horizon 20 --iterations 60 --time-limit 130
  step 180 push_eval benchmarks/eval_walker.py --backend mjx \
    --params "$out/push_train/controller.npz" --forces 5 10 \
    --largest 2 4 6 8 10 12 15 20 25 30
elif [ "$part" = e ]; then
  # The control suite's walker on MJX, from its MJCF (WALKER_XML, written by
  # bench_walker_suite.py --export-model where dm_control is installed), each particle
  # scored from rest and from WALKER_STARTS (default 7) noisy standing starts of
  # +-WALKER_NOISE (default 0.03, three times the evaluation's: the CPU runs held on
  # fresh starts only when trained on harder ones), with a wide reflex (the balance
  # that the walker needs: held joints alone topple it within seconds): stand imitates
  # a stance (the gait at a tenth of its size), walk steps of 7 cm every 0.45 s with
  # straighter knees at three quarters of their size (the CPU's committed walk); the
  # return stops once the torso drops below 1 m. WALKER_INIT, a folder holding earlier
  # runs' suite_walker_<task>_controller.npz and _cpu_cpu.json (benchmarks/results),
  # starts from those controllers instead of an imitation. WALKER_PARTICLES: default 512;
  # WALKER_SCALE: the gait's size for every task run.
  # The solver is capped at 10 iterations (20 line-search), which follow dm_control's
  # physics as its own 100 (50) do (tests/test_suite.py) and bound MJX's batched loop.
  # MJX's Warp implementation (WALKER_IMPL, default warp: the warp extra) is the one
  # that gets a swarm through its iterations: bench_walker_mjx.py measured JAX's
  # rollouts of the walker on an H200 at a fifth of Warp's rate at 256 worlds, and
  # they did not finish at 4096 within the time box.
  # dm_control's evaluation runs afterwards where it is installed. WALKER_TASKS:
  # the tasks (default: walk, then stand), about 270 s each.
  for task in ${WALKER_TASKS:-walk stand}; do
    scale=0.1 plan=()
    [ "$task" = walk ] && scale=0.75 plan=(--step-length 0.07 --step-period 0.45
      --com-height 0.27)
    scale=${WALKER_SCALE:-$scale}
    init=()
    [ -n "${WALKER_INIT:-}" ] && init=(--init "$WALKER_INIT/suite_walker_${task}_controller.npz"
      --init-record "$WALKER_INIT/suite_walker_${task}_cpu_cpu.json")
    step 270 "suite_$task" benchmarks/bench_walker_suite.py --model "${WALKER_XML:?}" \
      --task "$task" --backend mjx --particles "${WALKER_PARTICLES:-512}" \
      --iterations 400 --horizon 1000 --starts "${WALKER_STARTS:-7}" \
      --start-noise "${WALKER_NOISE:-0.03}" --time-limit 170 --skip-evaluation \
      --reflex-range 3 --gait-scale "$scale" "${plan[@]}" --fall-height 1.0 \
      --solver-iterations 10 --ls-iterations 20 --impl "${WALKER_IMPL:-warp}" \
      "${init[@]}" \
      --controller "$out/suite_${task}_controller.npz"
  done
elif [ "$part" = w ]; then
  # MJX's JAX and Warp implementations in one run (the warp extra installed): the
  # biped, then the control suite's walker (WALKER_XML, as for part e) at a swarm
  # iteration's sizes.
  step 300 mjx_warp benchmarks/bench_mjx.py --sizes 16384 65536 --impl jax warp
  step 240 mjx_walker benchmarks/bench_walker_mjx.py --model "${WALKER_XML:?}" \
    --sizes 256 4096 --steps 1000 --impl warp jax --solvers 10/20
else
  # The swarm fitness's compile, whole against blocked over T: a case a process, each
  # boxed (the whole form at 65536 x 1000 did not compile in 190 s on an H200).
  step 150 fitness_compile benchmarks/bench_fitness_compile.py --timeout 35
  step 120 mjx_cg benchmarks/bench_mjx.py --sizes 16384 65536 --solver CG
  step 120 mjx_newton_2_4 benchmarks/bench_mjx.py --sizes 16384 65536 \
    --iterations 2 --ls-iterations 4
  step 150 walker benchmarks/eval_walker.py --backend mjx
  step 150 multi_device benchmarks/bench_multi_device.py --per-device 262144 \
    --total 1048576 --mjx-per-device 8192 --mjx-total 32768
fi
tail -n 3 "$out/suite.log"
