# Work units in the database (migration 0015) and the workers that run them (issue 17).
geolift_add_library(jobs
  SOURCES queue.h queue.cc worker.h worker.cc image_jobs.h image_jobs.cc slurm.h slurm.cc
          lift_jobs.h lift_jobs.cc resection_jobs.h resection_jobs.cc
  PUBLIC_DEPS geolift_lift geolift_query geolift_resect geolift_segment geolift_sql geolift_core
              nlohmann_json::nlohmann_json)
