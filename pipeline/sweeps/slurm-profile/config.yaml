# A Snakemake profile for a Slurm cluster: `heapfoam sweep SPEC --profile DIR` with DIR a copy
# of this folder (pipeline/sweeps/slurm-profile), edited for the cluster. Each point is one
# Slurm job; its OpenFOAM ranks (the spec's `ranks`) are asked for as Slurm tasks by the
# Snakefile (resources: tasks = ranks, cpus_per_task = 1, ranks = ranks), so a CFD point gets
# one allocation for its mpirun. The runs folder must be on a filesystem the nodes share, and
# the nodes must reach the same Python (the venv heapfoam was installed in).
executor: slurm
jobs: 100                 # points queued at once
latency-wait: 60          # seconds for a node's files to appear on the shared filesystem
retries: 0                # a failed point is recorded in its status.json; `--retry` reruns it
default-resources:
  slurm_partition: "compute"   # edit: the cluster's partition
  slurm_account: "myproject"   # edit: the account to charge
  runtime: 30                  # minutes; the Snakefile asks 24 h for a CFD point
set-resources:
  collect:
    runtime: 10
