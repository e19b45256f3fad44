# cluster: batch schedulers as batch work sees them (Slurm: options, task states, a client running
# sbatch, scontrol and scancel). Used by the pipeline's --slurm batch runs and the service's Slurm executor.
m23_add_library(NAME cluster
  SRCS
    slurm.cc
  PUBLIC_LINK_LIBS
    m23::core
)
