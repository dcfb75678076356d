# A Snakemake profile for a Slurm cluster: `heapfoam sweep SPEC --profile DIR` with DIR a copy
# of this folder (pipeline/sweeps/slurm-profile), edited for the cluster where it says "edit".
# Each point is one Slurm job. A point on N ranks (the spec's `ranks`) asks for N tasks of one
# CPU (sbatch --ntasks=N --cpus-per-task=1) and starts its OpenFOAM ranks in that allocation
# with `srun --mpi=pmix -n N` (export HEAPFOAM_MPIRUN before the sweep for another launcher,
# e.g. "srun --mpi=pmi2 -n {ranks}"). The runs folder must be on a filesystem the nodes share,
# and the nodes must reach the same Python (the venv heapfoam was installed in).
# tests/test_slurm.py runs sweeps through this profile on a real one-node Slurm.
executor: slurm
jobs: 100                 # points queued at once
latency-wait: 60          # seconds for a node's files to appear on the shared filesystem
retries: 0                # a failed point is recorded in its status.json; `--retry` reruns it
# Job states from squeue, which works without Slurm's accounting (sacct needs slurmdbd). A
# finished job stays in squeue for the cluster's MinJobAge (`scontrol show config`), which must
# be at least 3 x 40 s (the first status check's delay), else the plugin falls back to sacct.
slurm-status-command: squeue
default-resources:
  slurm_partition: "compute"   # edit: the cluster's partition (`sinfo -s` lists them)
  slurm_account: "myproject"   # edit: the account to charge; delete the line without accounts
# Time: the Snakefile asks 30 minutes for a point of the cheap tiers, 24 h for a CFD point.
# Edit below the partition's limit (`sinfo -o "%P %l"`) by uncommenting, in minutes:
# set-resources:
#   point:
#     runtime: 600
#
# What it submits for a CFD point of a spec with ranks = 4 (`heapfoam sweep SPEC --profile DIR
# --dry-run` lists the jobs with these resources):
#   sbatch --parsable --job-name <run id> --output <sweep>/.snakemake/slurm_logs/rule_point/
#     <point>/%j.log --export=ALL --comment rule_point_wildcards_<point> -A myproject
#     -p compute -t 1440 --mem 8000 --ntasks=4 --cpus-per-task=1 -D <sweep>
#     --wrap=<python> -m snakemake --snakefile <sweep>/Snakefile
#     --target-jobs 'point:point=<point>' ... --executor slurm-jobstep --jobs 1 --mode remote
