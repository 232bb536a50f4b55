# The service image: the core, the server and its migrations. Kernels compile on first use
# and are cached in the image's site-packages by numba.
FROM python:3.11-slim
WORKDIR /app
COPY pyproject.toml README.md alembic.ini ./
COPY mofql ./mofql
COPY server ./server
RUN pip install --no-cache-dir -e '.[server,postgres,ray]'
ENV MOFQL_DATABASE_URL=sqlite:////data/mofql.db MOFQL_HOST=0.0.0.0
VOLUME /data
EXPOSE 8000
CMD ["mofql", "serve"]
