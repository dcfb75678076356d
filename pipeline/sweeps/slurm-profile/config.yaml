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
#
# What it submits, shown here without a cluster (sbatch, sacctmgr replaced by scripts that
# print their arguments) for a point of a spec with ranks = 4:
#   sbatch --parsable --job-name <run id> --output <sweep>/.snakemake/slurm_logs/rule_point/
#     <point>/%j.log --export=ALL --comment rule_point_wildcards_<point> -A myproject
#     -p compute -t 30 --mem 8000 --ntasks=4 --cpus-per-task=1 -D <sweep>
#     --wrap=<python> -m snakemake --snakefile <sweep>/Snakefile
#     --target-jobs 'point:point=<point>' ... --executor slurm-jobstep --jobs 1 --mode remote
# `heapfoam sweep SPEC --profile DIR --dry-run` lists the jobs with these resources.
