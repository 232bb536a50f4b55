# The service image, made from the wheel: the first stage builds it from the sources, the
# second installs it with its server, postgres and ray extras at the versions of
# requirements.lock (`make lock` makes that file again) and keeps nothing of the checkout.
# Kernels compile on first use and are cached in the image's site-packages by numba.
FROM python:3.11-slim AS wheel
WORKDIR /src
COPY pyproject.toml README.md ./
COPY mofql ./mofql
COPY server ./server
COPY client ./client
RUN pip wheel --no-cache-dir --no-deps . -w /dist

FROM python:3.11-slim
COPY requirements.lock /tmp/
COPY --from=wheel /dist /tmp/dist
RUN pip install --no-cache-dir -c /tmp/requirements.lock \
        "$(ls /tmp/dist/mofql-*.whl)[server,postgres,ray]" \
    && rm -r /tmp/dist /tmp/requirements.lock
ENV MOFQL_DATABASE_URL=sqlite:////data/mofql.db MOFQL_HOST=0.0.0.0
WORKDIR /data
VOLUME /data
EXPOSE 8000
CMD ["mofql", "serve"]
